"""Exact-sequence accuracy of `narrated.language.sequence.parse_sequence` on the multi-goal sets (issue 22).

A sentence with gold `goals` is right when the parsed goal sequence equals it exactly (subject phrase,
relation, object phrase, in order); a sentence with gold `refused` is right when it is refused with that
kind (negated / question / clause). `held_out.jsonl` was written before the parser existed and is
never tuned on; `dev.jsonl` is.

    .venv/bin/python benchmarks/sequence_accuracy.py [--sets dev held_out] [--show]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from narrated.language.sequence import ClauseError, UnsupportedInstructionError, goal_sequence
from narrated.language.types import NegatedRelationError, ParseError

DATA = Path(__file__).resolve().parents[1] / "tests" / "language" / "data" / "sequences"


def refusal_kind(error: ParseError) -> str:
    """The kind of refusal an error is: negated, question, clause or parse (any other `ParseError`)."""
    if isinstance(error, UnsupportedInstructionError):
        return error.kind
    if isinstance(error, NegatedRelationError):
        return "negated"
    return "clause" if isinstance(error, ClauseError) else "parse"


def predict(sentence: str):
    """The parsed sequence as lists, or ``{"refused": kind}``."""
    try:
        return [[g.subject, g.relation, g.object] for g in goal_sequence(sentence)]
    except ParseError as error:
        return {"refused": refusal_kind(error)}


def score(rows: list[dict]) -> tuple[int, int, int, int, list[tuple[str, object, object]]]:
    """(right sequences, sequences, right refusals, refusals, failures)."""
    right = total = refused_right = refused_total = 0
    failures = []
    for row in rows:
        gold = row["goals"] if "goals" in row else {"refused": row["refused"]}
        got = predict(row["sentence"])
        ok = got == gold
        if "goals" in row:
            right, total = right + ok, total + 1
        else:
            refused_right, refused_total = refused_right + ok, refused_total + 1
        if not ok:
            failures.append((row["sentence"], gold, got))
    return right, total, refused_right, refused_total, failures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", nargs="+", default=["dev", "held_out"], choices=["dev", "held_out"])
    parser.add_argument("--show", action="store_true", help="print each wrong sentence")
    args = parser.parse_args()
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    for name in args.sets:
        rows = [json.loads(line) for line in (DATA / f"{name}.jsonl").read_text().splitlines() if line.strip()]
        right, total, refused_right, refused_total, failures = score(rows)
        print(f"{name}: exact sequences {right}/{total} = {right / total:.3f}; "
              f"refusals {refused_right}/{refused_total}; {len(rows)} sentences")
        if args.show:
            for sentence, gold, got in failures:
                print(f"  {sentence!r}\n    gold {gold}\n    got  {got}")


if __name__ == "__main__":
    main()
