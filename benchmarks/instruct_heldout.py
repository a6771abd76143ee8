"""Success of `narrated instruct` on held-out instructions the templates never used (written before training).

For each sentence of ``benchmarks/data/instruct_heldout.jsonl`` (48 sentences, 6 relations x seen /
unseen objects): is the goal understood (subject, relation, reference as written in the file), and does
the policy carry it out (the ground-truth rule after the rollout) on `--layouts` test layouts? A
misunderstood sentence counts as failed on every layout.

    python benchmarks/instruct_heldout.py                       # the shipped policy
    python benchmarks/instruct_heldout.py --policy DIR --layouts 5
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

DATA = Path(__file__).parent / "data" / "instruct_heldout.jsonl"


def main() -> None:
    from narrated.policy.instruct import Config, InstructionError, instruct, task_from_sentence

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=None, help="policy folder (default: the shipped policy)")
    parser.add_argument("--layouts", type=int, default=5, help="test layouts per sentence")
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    rows = [json.loads(line) for line in args.data.read_text().splitlines() if line.strip()]
    started = time.time()
    by_relation, by_split, understood, successes = defaultdict(list), defaultdict(list), 0, []
    for row in rows:
        try:
            task = task_from_sentence(row["sentence"])
            ok = (task.subject, task.relation, task.reference) == (row["subject"], row["relation"], row["reference"])
        except InstructionError as error:
            ok, task = False, error
        understood += ok
        outcomes = []
        for layout in range(args.layouts):
            if not ok:
                outcomes.append(False)
                continue
            result = instruct(Config(row["sentence"], policy=args.policy, seed=layout, detector=False))
            outcomes.append(result["success"])
        rate = sum(outcomes) / len(outcomes)
        successes.append(rate)
        by_relation[row["relation"]].append(rate)
        by_split[row["split"]].append(rate)
        if rate < 1:
            print(f"  {rate:.2f}  {row['sentence']!r} -> {task}")
    mean = sum(successes) / len(successes)
    print(f"instructions: {len(rows)}, understood {understood / len(rows):.3f}, success {mean:.3f} "
          f"({args.layouts} layouts each, {time.time() - started:.0f} s)")
    for name, group in (*sorted(by_relation.items()), *sorted(by_split.items())):
        print(f"  {name}: {sum(group) / len(group):.3f} over {len(group)} sentences")
    print(f"command: python benchmarks/instruct_heldout.py --layouts {args.layouts}"
          + (f" --policy {args.policy}" if args.policy else ""))


if __name__ == "__main__":
    main()
