"""Table 2b of trained policies on the widened task family: success by the rule per relation and split.

Each policy (a folder written by ``narrated train-policy --task relations``) runs greedily on the same
test episodes of ``PlaceRelation-v0`` restricted to one relation (`narrated.policy.evaluate`'s layouts,
seeds from TEST_SEED_START), every (subject, relation, reference) triple that physics allows
(`narrated.sim.affordances`). Beside each cell: the success on the episodes whose triple the family had
before it was widened (``--before``: those triples as a JSON list of [subject, relation, reference],
e.g. from the ``RELATION_ASSETS`` of commit b1dce3c's ``policy/envs/tasks.py``) and on the new ones.

    python benchmarks/policy_family.py --policies src/narrated/policy/default /work/h5/default_old --episodes 200
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time

from narrated.goals import RELATIONS
from narrated.seeds import TEST_SEED_START

SPLITS = ("seen", "unseen")


def _run(job: tuple[str, str, str, int]) -> list[tuple[str, str, str, bool]]:
    """(subject, relation, reference, success) of one policy's test episodes of one relation and split."""
    import torch

    from narrated.policy.checkpoint import load_policy
    from narrated.policy.envs.place import PlaceObjectEnv

    torch.set_num_threads(1)
    folder, relation, split, episodes = job
    policy = load_policy(folder)
    env = PlaceObjectEnv(obs_mode=policy.obs_mode, split=split, relations=(relation,),
                         goal_encoding=policy.goal_encoding)
    rows = []
    try:
        for seed in range(TEST_SEED_START, TEST_SEED_START + episodes):
            observation, info = env.reset(seed=seed)
            terminated = False
            while not terminated:
                observation, _, terminated, _, info = env.step(policy.act(observation))
            task = env.episode.task
            rows.append((task.subject, relation, task.reference, bool(info["is_success"])))
    finally:
        env.close()
    return rows


def _rate(rows) -> str:
    return f"{sum(r[3] for r in rows) / len(rows):.3f} ({len(rows)})" if rows else "– (0)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", nargs="+", required=True)
    parser.add_argument("--episodes", type=int, default=200, help="test episodes per relation and split")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--before", help="JSON list of [subject, relation, reference] the family had before")
    args = parser.parse_args()
    before = {tuple(t) for t in json.load(open(args.before))} if args.before else None
    start = time.time()
    jobs = [(folder, relation, split, args.episodes) for folder in args.policies for relation in RELATIONS
            for split in SPLITS]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = dict(zip(jobs, pool.map(_run, jobs), strict=True))
    for folder in args.policies:
        print(f"\n{folder}")
        print("| split | " + " | ".join(RELATIONS) + " | average |")
        print("|---" * (len(RELATIONS) + 2) + "|")
        for split in SPLITS:
            rates = [sum(r[3] for r in results[(folder, rel, split, args.episodes)]) / args.episodes
                     for rel in RELATIONS]
            print(f"| {split} | " + " | ".join(f"{v:.3f}" for v in rates) + f" | {sum(rates) / len(rates):.3f} |")
        if before is not None:
            for split in SPLITS:
                rows = [r for rel in RELATIONS for r in results[(folder, rel, split, args.episodes)]]
                old = [r for r in rows if r[:3] in before]
                new = [r for r in rows if r[:3] not in before]
                print(f"{split}: triples of the family before {_rate(old)}, new triples {_rate(new)}")
    print(f"\n{time.time() - start:.0f} s wall; python benchmarks/policy_family.py --policies "
          f"{' '.join(args.policies)} --episodes {args.episodes} --workers {args.workers}"
          + (f" --before {args.before}" if args.before else ""))


if __name__ == "__main__":
    main()
