"""How the teacher's directional placements change HardNeg, measured on validation images, not Table 1's.

For each variant of `narrated.sim.teacher.TeacherConfig`'s ``beside_distance`` / ``beside_spread``
and each seed: generate the 14 training videos (seeds ``1000 * seed ...``, as the benchmark does),
fine-tune HardNeg from the seed's pretrained checkpoint and HardNeg from scratch, and score images of
*validation* seeds (benchmark seed ``VALIDATION_SEED + seed``, which neither training nor Table 1's
seeds 0-2 use). The teacher's default was chosen from this table, so Table 1 stays a held-out test.

Reuses each seed's pretrained checkpoint from `narrated benchmark rewards --out OUT`; datasets and
image sets are cached under CACHE. Prints mean ± std over seeds of the in/behind/left/right average.

Run: python benchmarks/teacher_variants.py --out results/rewards --cache data/cache
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from narrated.demos.generate import Config as GenerateConfig
from narrated.demos.generate import generate_dataset
from narrated.reward.benchmark import cached_examples
from narrated.reward.detector import RewardDetector
from narrated.reward.evaluation import accuracy_by_relation, build_benchmark
from narrated.reward.finetune import Config, finetune
from narrated.reward.pairs import demonstration_examples
from narrated.reward.scenes import BoxExamples
from narrated.seeds import reward_benchmark_video_seed

VALIDATION_SEED = 50
#: key -> (description, beside_distance in metres, beside_spread)
VARIANTS = {
    "before": ("8-14 cm, spread 25% (before)", (0.08, 0.14), 0.25),
    "default": ("5-14 cm, spread 35% (default)", (0.05, 0.14), 0.35),
    "nearer": ("4-12 cm, spread 45%", (0.04, 0.12), 0.45),
    "between": ("6-14 cm, spread 30%", (0.06, 0.14), 0.30),
}


def validation_set(cache: Path, split: str, seed: int) -> BoxExamples:
    return cached_examples(cache / f"validation_{split}_100_seed{VALIDATION_SEED + seed}.npz",
                           lambda: build_benchmark(100, VALIDATION_SEED + seed, split, progress=False))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/rewards"))
    parser.add_argument("--cache", type=Path, default=Path("data/cache"))
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--videos", type=int, default=14, help="training videos per seed (the paper: 14)")
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS),
                        help="which variants to run (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    began = time.perf_counter()
    print(f"command: python benchmarks/teacher_variants.py --out {args.out} --cache {args.cache} --seeds {args.seeds} "
          f"--videos {args.videos} --variants {' '.join(args.variants)}")
    print("variant | HardNeg seen | HardNeg unseen | HardNeg-scratch seen | HardNeg-scratch unseen")
    for name in args.variants:
        description, distance, spread = VARIANTS[name]
        results: dict[str, list[float]] = {}
        for seed in range(args.seeds):
            tag = f"{distance[0]:g}-{distance[1]:g}_{spread:g}"
            data = args.cache / f"nvd_teacher_{tag}_{args.videos}v_seed{seed}"
            generate_dataset(GenerateConfig(out=data, videos=args.videos, seed=reward_benchmark_video_seed(seed),
                                            workers=args.workers,
                                            beside_distance=distance, beside_spread=spread), progress=False)
            demos = demonstration_examples(data, videos=args.videos)
            base = Config(data=data, out=args.out / "teacher_variants" / "current", seed=seed, runs=None,
                          videos=args.videos,
                          progress=False, init=args.out / f"seed{seed}" / "pretrained")
            for row, config in (("HardNeg", base), ("HardNeg-scratch", replace(base, init=None))):
                finetune(config, demos=demos)
                detector = RewardDetector.load(config.out)
                for split in ("seen", "unseen"):
                    bench = validation_set(args.cache, split, seed)
                    scores, thresholds = detector.score_examples(bench)
                    accuracy = accuracy_by_relation(scores > thresholds, bench)["avg"]
                    results.setdefault(f"{row} {split}", []).append(accuracy)
        cells = [f"{np.mean(v):.3f} ± {np.std(v):.3f}" for v in results.values()]
        print(f"{description} | " + " | ".join(cells), flush=True)
    print(f"wall time {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
