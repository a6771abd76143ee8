"""Fine-tuning variants of the relation module, scored on validation images and probes (not Table 1's).

For each training seed: the 14 videos of ``CACHE/nvd_seen_14v_seed{seed}_<tag>`` (the datasets `narrated
benchmark rewards --cache CACHE` generates and reuses; made here when missing), fine-tuned from scratch
(HardNeg-scratch) and, with ``--pretrained OUT``, from ``OUT/seed{seed}/pretrained`` (HardNeg); each
checkpoint is scored by `benchmarks/reward_probe.py`'s validation images (benchmark seeds 50-52) and
probes. Prints per-relation accuracy and probe rates, then a summary over seeds.

Run: python benchmarks/reward_variants.py --cache /tmp/t1/cache --probe-cache /tmp/probe --variants default
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reward_probe import evaluate, probe_sets, report, validation_sets  # noqa: E402

from narrated.config.relation_training import RelationShape  # noqa: E402
from narrated.reward.benchmark import demonstration_dataset  # noqa: E402
from narrated.reward.detector import RewardDetector  # noqa: E402
from narrated.reward.finetune import Config, finetune  # noqa: E402
from narrated.reward.pairs import demonstration_examples  # noqa: E402

#: key -> changes to `narrated.reward.finetune.Config`
VARIANTS = {
    "default": {},
    "before": {"shift": 0.0, "mined_negatives": 0},
    "ref3": {"reference_negatives": 3, "any_negatives": 0},
    "ref6": {"reference_negatives": 6, "any_negatives": 0},
    "any3": {"reference_negatives": 0, "any_negatives": 3},
    "ref3any3": {"reference_negatives": 3, "any_negatives": 3},
    "mined3": {"mined_negatives": 3},
    "mined6": {"mined_negatives": 6},
    "contain": {"model": RelationShape(containment=True)},
    "contain_mined3": {"model": RelationShape(containment=True), "mined_negatives": 3},
    "shift10": {"shift": 0.1},
    "shift20": {"shift": 0.2},
    "shift10_mined3": {"shift": 0.1, "mined_negatives": 3},
    "shift10_contain_mined3": {"shift": 0.1, "model": RelationShape(containment=True), "mined_negatives": 3},
    "shift20_mined3": {"shift": 0.2, "mined_negatives": 3},
    "shift20_mined6": {"shift": 0.2, "mined_negatives": 6},
    "shift20_mined3_bce": {"shift": 0.2, "mined_negatives": 3, "score_bce": 1.0},
    "shift10_mined3_bce": {"shift": 0.1, "mined_negatives": 3, "score_bce": 1.0},
    "shift10_minedany3": {"shift": 0.1, "mined_negatives": 3, "mined_scope": "any"},
    "shift10_minedany3_bce": {"shift": 0.1, "mined_negatives": 3, "mined_scope": "any", "score_bce": 1.0},
}


def summary_line(key: str, results: list[dict]) -> str:
    """One line: mean over seeds of the validation averages and the probe rates, and the worst seed."""
    def mean(pick) -> float:
        return float(np.mean([pick(r) for r in results]))

    worst = min(min(r["seen"]["avg per seed"] + r["unseen"]["avg per seed"]) for r in results)
    probes = [k for k in results[0] if isinstance(results[0][k], tuple)]
    rates = " ".join(f"{mean(lambda r, k=k: r[k][0]):.3f}" for k in probes)
    return (f"{key} | {mean(lambda r: r['seen']['avg']):.3f} | {mean(lambda r: r['unseen']['avg']):.3f} | "
            f"{worst:.3f} | {rates} | on {mean(lambda r: r['seen']['on']):.3f} / "
            f"{mean(lambda r: r['unseen']['on']):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("data/cache"), help="training datasets")
    parser.add_argument("--probe-cache", type=Path, default=Path("data/cache"), help="validation/probe image sets")
    parser.add_argument("--out", type=Path, default=Path("/tmp/reward_variants"), help="checkpoints written here")
    parser.add_argument("--pretrained", type=Path, default=None,
                        help="a `narrated benchmark rewards --out` folder: also fine-tune from its pretrained modules")
    parser.add_argument("--seeds", type=int, nargs="*", default=[0])
    parser.add_argument("--variants", nargs="*", default=["default"], choices=list(VARIANTS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    began = time.perf_counter()
    print("command: python benchmarks/reward_variants.py " + " ".join(sys.argv[1:]))
    validation, probes = validation_sets(args.probe_cache, 3), probe_sets(args.probe_cache)
    summary: dict[str, list[dict]] = {}
    for seed in args.seeds:
        data = demonstration_dataset(args.cache, 14, seed, progress=False)
        demos = demonstration_examples(data, videos=14)
        for name in args.variants:
            base = replace(Config(data=data, out=args.out / f"{name}_scratch_seed{seed}", init=None, seed=seed,
                                  runs=None, progress=False), **VARIANTS[name])
            configs = [("scratch", base)]
            if args.pretrained is not None:
                configs.append(("pretrained", replace(base, out=args.out / f"{name}_pretrained_seed{seed}",
                                                      init=args.pretrained / f"seed{seed}" / "pretrained")))
            for init, config in configs:
                finetune(config, demos=demos)
                result = evaluate(RewardDetector.load(config.out), validation, probes)
                report(f"{name} {init} seed {seed} ({config.out})", result)
                summary.setdefault(f"{name} {init}", []).append(result)
    print("\nsummary (mean over seeds) | seen avg4 | unseen avg4 | worst seed | probes: far FP seen, unseen, "
          "behind FP seen, unseen, large recall seen, unseen | on")
    for key, results in summary.items():
        print(summary_line(key, results))
    print(f"wall time {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
