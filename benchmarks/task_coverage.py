"""The task family's coverage: every (subject, relation, reference) triple of the catalogue, whether physics
allows it (`narrated.sim.affordances`), and the oracle planner's success on the allowed ones (the ceiling).

The oracle (`narrated.policy.oracle.plan`: the best of the 4^5 release sequences by the ground-truth rule,
each candidate dropped in the episode's own physics and undone; the planner's verdict on the sequence it
found is the ceiling here, `oracle_success_rate` also executes it through `env.step`) runs on test
episodes of ``PlaceRelation-v0`` with the triple fixed (the reference in its default colour, the layout
drawn from the episode seed as in every test episode), one fresh env per subject.
Prints the coverage summary and one markdown matrix per relation (subjects x references: the ceiling of
an allowed triple, or why not), the table of docs/policy.md; ``--csv`` also writes every triple.

    python benchmarks/task_coverage.py --contact-episodes 20 --directional-episodes 3 --workers 2
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing
import time
from dataclasses import dataclass

from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.seeds import TEST_SEED_START
from narrated.sim import affordances
from narrated.sim.assets import asset, catalogue


@dataclass(frozen=True)
class Row:
    """One triple: the physics verdict and, when allowed, the oracle's measured ceiling."""

    subject: str
    relation: str
    reference: str
    possible: bool
    allowed: bool
    reason: str
    episodes: int = 0
    ceiling: float | None = None
    failed_seeds: tuple[int, ...] = ()


def _ceilings(job: tuple[str, tuple[tuple[str, int], ...]]) -> list[tuple[float, tuple[int, ...]]]:
    """The oracle's success on test episodes of each (relation, reference, episodes) of one subject.

    One fresh env per subject: an env's outcomes depend on the bodies it loaded before (their order and
    parking places), so a per-worker env would make the numbers depend on which worker ran what.
    """
    from narrated.policy.envs.place import PlaceObjectEnv
    from narrated.policy.envs.tasks import Task
    from narrated.policy.oracle import plan

    subject, triples = job
    env = PlaceObjectEnv(relations=RELATIONS)
    results = []
    try:
        for relation, reference, episodes in triples:
            env.task = Task(subject, reference, asset(reference).default_color, relation=relation)
            failed = []
            for seed in range(TEST_SEED_START, TEST_SEED_START + episodes):
                env.reset(seed=seed)
                _, success, _ = plan(env)  # its drop ran in the episode's physics (restored after), so not run twice
                if not success:
                    failed.append(seed)
            results.append((1 - len(failed) / episodes, tuple(failed)))
    finally:
        env.close()
    return results


def measure(contact_episodes: int, directional_episodes: int, workers: int,
            subjects: list[str] | None = None) -> list[Row]:
    """Every triple of the catalogue (of `subjects` only, if given), the allowed ones with their ceilings."""
    names = [spec.name for spec in catalogue()]
    rows = []
    for subject in subjects or names:
        for relation in RELATIONS:
            for reference in names:
                verdict = affordances.verdict(subject, relation, reference)
                episodes = directional_episodes if relation in DIRECTIONAL else contact_episodes
                rows.append(Row(subject, relation, reference, verdict.possible, verdict.allowed, verdict.reason,
                                episodes if verdict.allowed else 0))
    measured = [r for r in rows if r.allowed and r.episodes]
    jobs = [(subject, tuple((r.relation, r.reference, r.episodes) for r in measured if r.subject == subject))
            for subject in dict.fromkeys(r.subject for r in measured)]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        per_subject = pool.map(_ceilings, jobs, chunksize=1)
    results = {(subject, relation, reference): value
               for (subject, triples), values in zip(jobs, per_subject, strict=True)
               for (relation, reference, _), value in zip(triples, values, strict=True)}
    return [Row(**{**r.__dict__, "ceiling": results[(r.subject, r.relation, r.reference)][0],
                   "failed_seeds": results[(r.subject, r.relation, r.reference)][1]})
            if (r.subject, r.relation, r.reference) in results else r for r in rows]


def _cell(row: Row) -> str:
    if row.allowed:
        return "✓" if row.ceiling is None else f"{row.ceiling:.2f}"
    verdict = affordances.verdict(row.subject, row.relation, row.reference)
    return f"✗ {verdict.kept}/{verdict.drops}" if verdict.drops else "—"


def matrix(rows: list[Row], relation: str) -> list[str]:
    """The markdown matrix of one relation: holdable subjects down, references across."""
    subjects = [s for s in dict.fromkeys(r.subject for r in rows) if affordances.holdable(s).allowed]
    references = list(dict.fromkeys(r.reference for r in rows))
    by_key = {(r.subject, r.reference): r for r in rows if r.relation == relation}
    lines = [f"| {relation} | " + " | ".join(references) + " |", "|---" * (len(references) + 1) + "|"]
    for subject in subjects:
        lines.append(f"| **{subject}** | " + " | ".join(_cell(by_key[(subject, ref)]) for ref in references) + " |")
    return lines


def summary(rows: list[Row]) -> list[str]:
    """Coverage and ceiling lines."""
    possible = [r for r in rows if r.possible]
    allowed = [r for r in rows if r.allowed]
    measured = [r for r in allowed if r.ceiling is not None]
    low = [r for r in measured if r.ceiling < 0.99]
    lines = [f"triples: {len(rows)}; physically possible {len(possible)}; allowed {len(allowed)} "
             f"({len(allowed) / len(possible):.1%} of the possible)"]
    for relation in RELATIONS:
        these = [r for r in measured if r.relation == relation]
        if not these:
            continue
        ceilings = [r.ceiling for r in these]
        lines.append(f"  {relation}: {len(these)} allowed of {sum(r.possible for r in rows if r.relation == relation)} "
                     f"possible; oracle ceiling min {min(ceilings):.2f}, mean {sum(ceilings) / len(ceilings):.3f} "
                     f"({these[0].episodes} test episodes each)")
    lines.append(f"measured allowed triples with ceiling >= 0.99: {len(measured) - len(low)} of {len(measured)}")
    lines += [f"  below 0.99: {r.subject} {r.relation} {r.reference}: {r.ceiling:.2f} (failed seeds "
              f"{', '.join(str(s - TEST_SEED_START) for s in r.failed_seeds)} after TEST_SEED_START)" for r in low]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contact-episodes", type=int, default=50, help="test episodes per 'in' / 'on' triple")
    parser.add_argument("--directional-episodes", type=int, default=10,
                        help="test episodes per directional triple (0: not measured)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--subjects", nargs="+", help="only these subjects (a quick look)")
    parser.add_argument("--csv", help="also write every triple to this CSV file")
    args = parser.parse_args()
    start = time.time()
    rows = measure(args.contact_episodes, args.directional_episodes, args.workers, args.subjects)
    for line in summary(rows):
        print(line)
    for relation in RELATIONS:
        print()
        print("\n".join(matrix(rows, relation)))
    if args.csv:
        with open(args.csv, "w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(["subject", "relation", "reference", "possible", "allowed", "episodes", "ceiling",
                             "reason"])
            for r in rows:
                writer.writerow([r.subject, r.relation, r.reference, r.possible, r.allowed, r.episodes,
                                 "" if r.ceiling is None else f"{r.ceiling:.3f}", r.reason])
    print(f"\n{time.time() - start:.0f} s wall; python benchmarks/task_coverage.py --contact-episodes "
          f"{args.contact_episodes} --directional-episodes {args.directional_episodes} --workers {args.workers}")


if __name__ == "__main__":
    main()
