"""Exact-match accuracy of the utterance parser's backends on the test fixture.

An utterance counts as correct when the parsed (subject, relation, object) equals the expected goal
exactly, or, for utterances the fixture marks as errors, when the parser raises the expected error
(`UnsupportedRelationError` naming the relation, or `ParseError`).

Usage::

    python benchmarks/parser_accuracy.py [--backends rule spacy auto] [--show-failures]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from narrated.goals import Goal
from narrated.language import ParseError, UnsupportedRelationError, parse

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "language" / "data" / "parser_fixture.jsonl"


def load_fixture(path: Path = FIXTURE) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def outcome(sentence: str, backend: str) -> str:
    """What the parser made of a sentence, as a comparable string."""
    try:
        goal = parse(sentence, backend).goal
    except UnsupportedRelationError as error:
        return f"!unsupported {error.relation}"
    except ParseError:
        return "!parse"
    return f"{goal.subject} | {goal.relation} | {goal.object}"


def expected(entry: dict) -> str:
    if entry.get("error") == "unsupported":
        return f"!unsupported {entry['relation']}"
    if entry.get("error") == "parse":
        return "!parse"
    goal = Goal(entry["subject"], entry["relation"], entry["object"])
    return f"{goal.subject} | {goal.relation} | {goal.object}"


def evaluate(backend: str, entries: list[dict]) -> dict:
    started = time.perf_counter()
    results = [(entry, outcome(entry["sentence"], backend)) for entry in entries]
    seconds = time.perf_counter() - started
    groups = {
        "all": [r for r in results],
        "goals, template": [r for r in results if "error" not in r[0] and r[0]["style"] == "template"],
        "goals, free-form": [r for r in results if "error" not in r[0] and r[0]["style"] == "free"],
        "goals, held-out": [r for r in results if "error" not in r[0] and r[0]["style"] == "held-out"],
        "errors": [r for r in results if "error" in r[0]],
    }
    scores = {name: (sum(got == expected(e) for e, got in rows), len(rows)) for name, rows in groups.items()}
    failures = [(e["sentence"], expected(e), got) for e, got in results if got != expected(e)]
    return {"scores": scores, "failures": failures, "ms_per_utterance": 1000 * seconds / len(entries)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=["rule", "spacy"])
    parser.add_argument("--show-failures", action="store_true")
    args = parser.parse_args(argv)
    entries = load_fixture()
    print(f"command: python benchmarks/parser_accuracy.py {' '.join(sys.argv[1:])}".rstrip())
    print(f"fixture: {FIXTURE.relative_to(FIXTURE.parents[3])} ({len(entries)} utterances)")
    for backend in args.backends:
        try:
            report = evaluate(backend, entries)
        except ImportError as error:
            print(f"{backend}: unavailable ({error})")
            continue
        parts = [f"{name} {hit}/{n} = {hit / n:.1%}" for name, (hit, n) in report["scores"].items() if n]
        print(f"{backend}: exact match " + "; ".join(parts) + f"; {report['ms_per_utterance']:.2f} ms/utterance")
        if args.show_failures:
            for sentence, want, got in report["failures"]:
                print(f"    {sentence!r}\n        expected {want}\n        got      {got}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
