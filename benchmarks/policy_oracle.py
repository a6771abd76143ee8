"""The task's ceiling: the oracle planner (best of all 4^5 sequences by the ground-truth rule) on test seeds.

Also prints the coverage of the step schedule: the largest and 99th-percentile distance from a point
of the 15 x 40 cm region to the nearest release point. ``--relations`` measures the six-relation task
(``PlaceRelation-v0``) per relation instead of the "in" task.

    python benchmarks/policy_oracle.py --episodes 200
    python benchmarks/policy_oracle.py --episodes 200 --relations
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from narrated.goals import RELATIONS
from narrated.policy.envs.place import REGION_SIZE, TEST_SEED_START, release_offsets
from narrated.policy.oracle import ALL_SEQUENCES, oracle_success_rate


def coverage() -> tuple[float, float]:
    """(max, 99th percentile) distance (cm) from region points to the nearest release point."""
    half = np.asarray(REGION_SIZE) / 2
    xs, ys = np.meshgrid(np.linspace(-half[0], half[0], 61), np.linspace(-half[1], half[1], 161))
    grid = np.c_[xs.ravel(), ys.ravel()]
    points = release_offsets(ALL_SEQUENCES)
    nearest = np.sqrt(((grid[:, None] - points[None]) ** 2).sum(-1)).min(1)
    return float(nearest.max() * 100), float(np.percentile(nearest, 99) * 100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--relations", action="store_true", help="the six-relation task, per relation")
    args = parser.parse_args()
    worst, p99 = coverage()
    print(f"schedule coverage: max {worst:.2f} cm, 99th percentile {p99:.2f} cm to the nearest release point")
    tasks = [(relation,) for relation in RELATIONS] if args.relations else [None]
    for relations, split in ((r, s) for r in tasks for s in ("seen", "unseen")):
        start = time.time()
        result = oracle_success_rate(split, range(TEST_SEED_START, TEST_SEED_START + args.episodes),
                                     relations=relations)
        name = relations[0] if relations else "in (PlaceObject-v0)"
        print(f"oracle {name}, {split}: success {result['success']:.3f} over {result['episodes']} test episodes, "
              f"{result['mean_drops']:.2f} drops simulated per episode, {time.time() - start:.0f} s; "
              f"failed seeds {result['failed_seeds']}")


if __name__ == "__main__":
    main()
