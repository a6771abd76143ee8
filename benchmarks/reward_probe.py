"""Validation probe of reward checkpoints: per-relation accuracy on validation images, and the "in"
decision on far-from-container subjects and on large subjects in small containers.

Nothing here uses Table 1's images (benchmark seeds 0-2):

* validation images: `build_benchmark` at benchmark seeds 50-52 (as `benchmarks/teacher_variants.py`),
  all six relations, seen and unseen assets;
* far probe (`narrated.reward.probes.far_probe`): "in" said of a subject 8-20 cm from a container in
  any direction; a second set straight behind it (within 17 degrees), 10-14 cm. Every acceptance is a
  false positive;
* large-in-small probe: the largest subjects inside the smaller containers; every rejection is a miss.

Run: python benchmarks/reward_probe.py --cache /tmp/probe [--checkpoints DIR ...]
(default: the shipped checkpoint). Image sets are cached under --cache.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import torch

from narrated.reward.benchmark import cached_examples
from narrated.reward.detector import DEFAULT_CHECKPOINT, RewardDetector
from narrated.reward.evaluation import TABLE1_RELATIONS, accuracy_by_relation, build_benchmark
from narrated.reward.probes import far_probe, large_in_small_probe
from narrated.reward.scenes import BoxExamples

VALIDATION_SEED = 50
RELATION_ORDER = (*TABLE1_RELATIONS, "in front of", "on")
#: (name, distance range m, angle range rad, images per (subject, container) pair for seen / unseen).
FAR_SETS = (
    ("far 8-20 cm, any direction", (0.08, 0.20), (-math.pi, math.pi), (20, 75)),
    ("straight behind 10-14 cm", (0.10, 0.14), (-0.3, 0.3), (8, 30)),
)


def validation_sets(cache: Path, seeds: int) -> dict[str, list[BoxExamples]]:
    """The validation benchmark images of each split (one set per validation seed)."""
    return {split: [cached_examples(cache / f"validation_{split}_100_seed{VALIDATION_SEED + s}.npz",
                                    lambda split=split, s=s: build_benchmark(100, VALIDATION_SEED + s, split))
                    for s in range(seeds)] for split in ("seen", "unseen")}


def probe_sets(cache: Path) -> dict[str, BoxExamples]:
    """The far probes and the large-in-small probe of each split (cached)."""
    sets = {}
    for index, (name, distance, angles, per_pair) in enumerate(FAR_SETS):
        for split, count in zip(("seen", "unseen"), per_pair, strict=True):
            path = cache / f"probe_far{index}_{split}.npz"
            sets[f"{name} ({split})"] = cached_examples(
                path, lambda d=distance, a=angles, n=count, sp=split, i=index: far_probe(n, i, sp, d, a)[0])
    for split in ("seen", "unseen"):
        sets[f"large in small ({split})"] = cached_examples(
            cache / f"probe_large_{split}.npz", lambda sp=split: large_in_small_probe(25, 0, sp))
    return sets


def evaluate(detector: RewardDetector, validation: dict[str, list[BoxExamples]],
             probes: dict[str, BoxExamples]) -> dict:
    """Per-relation validation accuracy (mean over seeds) and probe acceptance rates."""
    result: dict = {}
    for split, sets in validation.items():
        tables = []
        for bench in sets:
            scores, thresholds = detector.score_examples(bench)
            tables.append(accuracy_by_relation(scores > thresholds, bench))
        result[split] = {key: float(np.mean([t[key] for t in tables])) for key in tables[0]}
        result[split]["avg per seed"] = [t["avg"] for t in tables]
    for name, examples in probes.items():
        scores, thresholds = detector.score_examples(examples)
        result[name] = (float(np.mean(scores > thresholds)), len(examples))
    return result


def report(name: str, result: dict) -> None:
    print(f"\n== {name}")
    print("validation (benchmark seeds 50-52) | " + " | ".join(RELATION_ORDER) + " | avg4 | avg4 per seed")
    for split in ("seen", "unseen"):
        row = result[split]
        print(f"{split:6s} | " + " | ".join(f"{row[r]:.3f}" for r in RELATION_ORDER)
              + f" | {row['avg']:.3f} | " + " ".join(f"{v:.3f}" for v in row["avg per seed"]))
    for key, value in result.items():
        if isinstance(value, tuple):
            label = "accepted (false positives)" if key.startswith(("far", "straight")) else "accepted (recall)"
            print(f"{key}: {label} {value[0]:.3f} of {value[1]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("data/cache"))
    parser.add_argument("--checkpoints", type=Path, nargs="*", default=[DEFAULT_CHECKPOINT])
    parser.add_argument("--seeds", type=int, default=3, help="validation seeds (50, 51, ...)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    began = time.perf_counter()
    print(f"command: python benchmarks/reward_probe.py --cache {args.cache} --seeds {args.seeds} --checkpoints "
          + " ".join(str(c) for c in args.checkpoints))
    args.cache.mkdir(parents=True, exist_ok=True)
    validation = validation_sets(args.cache, args.seeds)
    probes = probe_sets(args.cache)
    for checkpoint in args.checkpoints:
        report(str(checkpoint), evaluate(RewardDetector.load(checkpoint), validation, probes))
    print(f"\nwall time {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
