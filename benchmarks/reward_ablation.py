"""What each change to hard-negative fine-tuning is worth: Table 1 averages per variant, over seeds.

Reuses what `narrated benchmark rewards --out OUT --cache CACHE` left behind (the generated videos and
the benchmark images in CACHE, each seed's pretrained checkpoint in OUT) and fine-tunes each variant
again on the same 14 videos per seed; prints mean ± std of the in/behind/left/right average, seen and
unseen objects, and writes ``ablation.csv`` into OUT.

Run: python benchmarks/reward_ablation.py --out results/rewards --cache data/cache
"""

from __future__ import annotations

import argparse
import csv
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from narrated.config.relation_training import RelationShape
from narrated.reward.benchmark import demonstration_dataset, image_file
from narrated.reward.detector import RewardDetector
from narrated.reward.evaluation import BENCHMARK_VERSION, accuracy_by_relation
from narrated.reward.finetune import Config, finetune
from narrated.reward.pairs import demonstration_examples
from narrated.reward.scenes import BoxExamples

#: name -> (from the pretrained checkpoint?, `finetune.Config` overrides)
VARIANTS = {
    "scratch, CMN features, first frames (the paper's recipe)": (False, {"model": RelationShape(relative=False),
                                                                          "narrated_negatives": 0}),
    "scratch, + pairwise features": (False, {"narrated_negatives": 0}),
    "scratch, + pairwise features + narrated negatives (default)": (False, {}),
    "scratch, default + 3 later-frame negatives": (False, {"later_negatives": 3}),
    "pretrained, default (lr 5e-3)": (True, {}),
    "pretrained, default at lr 2e-3": (True, {"train": replace(Config.train, lr=2e-3)}),
}


def run_variant(out: Path, cache: Path, seeds: int, pretrained: bool, overrides: dict) -> dict[str, list[float]]:
    """Table 1 averages (seen, unseen) of one variant, one value per seed."""
    averages: dict[str, list[float]] = {"seen": [], "unseen": []}
    for seed in range(seeds):
        data = demonstration_dataset(cache, 14, seed, progress=False)
        demos = demonstration_examples(data, videos=14, later_negatives=overrides.get("later_negatives", 0))
        config = replace(Config(data=data, out=out / "ablation" / "current", seed=seed, runs=None, progress=False,
                                init=out / f"seed{seed}" / "pretrained" if pretrained else None), **overrides)
        finetune(config, demos=demos)
        detector = RewardDetector.load(config.out)
        for split in averages:
            bench = BoxExamples.load(image_file(cache, f"benchmark_v{BENCHMARK_VERSION}_{split}_100_seed{seed}"))
            scores, thresholds = detector.score_examples(bench)
            averages[split].append(accuracy_by_relation(scores > thresholds, bench)["avg"])
    return averages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/rewards"))
    parser.add_argument("--cache", type=Path, default=Path("data/cache"))
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    began = time.perf_counter()
    rows = []
    for name, (pretrained, overrides) in VARIANTS.items():
        averages = run_variant(args.out, args.cache, args.seeds, pretrained, overrides)
        row = {"variant": name}
        for split, values in averages.items():
            row[split] = f"{np.mean(values):.3f} ± {np.std(values):.3f}"
            row[f"{split}_per_seed"] = " ".join(f"{v:.3f}" for v in values)
        rows.append(row)
        print(f"{name:62s} seen {row['seen']}  unseen {row['unseen']}", flush=True)
    with open(args.out / "ablation.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wall time {time.perf_counter() - began:.0f} s; {args.out / 'ablation.csv'}")


if __name__ == "__main__":
    main()
