"""Accuracy of the utterance parser's backends on the test fixture and the real-style instruction sets.

Fixture (`tests/language/data/parser_fixture.jsonl`): an utterance counts as correct when the parsed
(subject, relation, object) equals the expected goal exactly, or, for utterances the fixture marks as
errors, when the parser raises the expected error (`UnsupportedRelationError` naming the relation,
`NegatedRelationError`, `MultipleGoalsError`, or `ParseError`). The 289 utterances of issue 11 are scored
apart from the ones appended for issue 23 (`failure_kinds.txt`, one group per construction).

Real-style sets (`tests/language/data/real_style/`, instructions worded like public robot and household
datasets): an instruction counts as correct when the subject's head noun, the relation and the object's
head noun are right (or the expected error is raised); whole-phrase matches are reported beside it. The
held-out and fresh sets are scored only when named.

Public sets (`tests/language/data/public/`, sentences copied verbatim from COCO captions, LIBERO, CALVIN and
ALFRED, annotated by the rule in its README): head noun + relation of every goal `parse_all` returns, or a
refusal where no goal is expected; *mislabelled goals* counts the returned goals that are not expected, and
*mislabelled sure goals* those of confidence at least `UNSURE` (what `narrated ingest` keeps).
`public_held_out`, `public_fresh` and `public_fresh2` (BridgeData V2) and `public_fresh3` / `4` / `5`
(Flickr30k captions, TEACh dialogue, Language-Table narration) are the sets never tuned on (see the README
for which parser each was first scored with); the sets of several sources are also scored per source.

Targets (`FIXTURE_TARGETS`, checked here rather than in the unit tests): exact-match accuracy on the
fixture's goal utterances of at least 0.97 for the rule backend and 0.85 for spaCy; the command exits 1
when a scored backend misses its target.

Usage::

    python benchmarks/parser_accuracy.py [--backends rule spacy auto]
        [--sets fixture tuning held_out fresh public_tuning public_held_out] [--show-failures]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from narrated.goals import Goal
from narrated.language import (
    UNSURE,
    MultipleGoalsError,
    NegatedRelationError,
    ParseError,
    UnsupportedRelationError,
    parse,
    parse_all,
)

DATA = Path(__file__).resolve().parents[1] / "tests" / "language" / "data"
FIXTURE = DATA / "parser_fixture.jsonl"
REAL_STYLE = {name: DATA / "real_style" / f"{name}.txt" for name in ("tuning", "held_out", "fresh", "fresh2")}
#: Sentences copied from public datasets (`tests/language/data/public/README.md`).
PUBLIC_SETS = ("tuning", "held_out", "fresh", "fresh2", "fresh3", "fresh4", "fresh5")
PUBLIC = {f"public_{name}": DATA / "public" / f"{name}.txt" for name in PUBLIC_SETS}
#: Words before "of" that name a quantity or a framing, so the head is after "of" ("a couple of horses").
QUANTITY_WORDS = frozenset(
    "couple group bunch pair lot lots number herd flock pile piece pieces slice slices row set handful variety "
    "few view photo picture image closeup close up".split()
)
#: Least exact-match accuracy on the fixture's goal utterances (not its error cases), per backend.
FIXTURE_TARGETS = {"rule": 0.97, "spacy": 0.85}


def load_fixture(path: Path = FIXTURE) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def outcome(sentence: str, backend: str) -> str:
    """What the parser made of a sentence, as a comparable string."""
    try:
        goal = parse(sentence, backend).goal
    except UnsupportedRelationError as error:
        return f"!unsupported {error.relation}"
    except NegatedRelationError:
        return "!negated"
    except MultipleGoalsError:
        return "!multiple"
    except ParseError:
        return "!parse"
    return f"{goal.subject} | {goal.relation} | {goal.object}"


def expected(entry: dict) -> str:
    if entry.get("error") == "unsupported":
        return f"!unsupported {entry['relation']}"
    if entry.get("error") in ("parse", "negated", "multiple"):
        return f"!{entry['error']}"
    goal = Goal(entry["subject"], entry["relation"], entry["object"])
    return f"{goal.subject} | {goal.relation} | {goal.object}"


def evaluate(backend: str, entries: list[dict]) -> dict:
    started, cpu = time.perf_counter(), time.process_time()
    results = [(entry, outcome(entry["sentence"], backend)) for entry in entries]
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    groups = {
        "all 289": [r for r in results if r[0]["style"] != "failure-kind"],
        "goals, template": [r for r in results if "error" not in r[0] and r[0]["style"] == "template"],
        "goals, free-form": [r for r in results if "error" not in r[0] and r[0]["style"] == "free"],
        "goals, held-out": [r for r in results if "error" not in r[0] and r[0]["style"] == "held-out"],
        "errors": [r for r in results if "error" in r[0] and r[0]["style"] != "failure-kind"],
        "issue-23 kinds": [r for r in results if r[0]["style"] == "failure-kind"],
    }
    scores = {name: (sum(got == expected(e) for e, got in rows), len(rows)) for name, rows in groups.items()}
    failures = [(e["sentence"], expected(e), got) for e, got in results if got != expected(e)]
    return {
        "scores": scores,
        "failures": failures,
        "ms_per_utterance": 1000 * seconds / len(entries),
        "cpu_ms_per_utterance": 1000 * cpu / len(entries),
    }


def load_real_style(path: Path) -> list[dict]:
    """Entries of a real-style set: ``sentence | subject | relation | object`` or an expected error."""
    entries = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        fields = [field.strip() for field in line.split("|")]
        if fields[1:] == ["!parse"]:
            entries.append({"sentence": fields[0], "error": "parse"})
        elif len(fields) == 3 and fields[1] == "!unsupported":
            entries.append({"sentence": fields[0], "error": "unsupported", "relation": fields[2]})
        elif len(fields) == 4:
            Goal(fields[1], fields[2], fields[3])  # a valid goal, or ValueError
            entries.append({"sentence": fields[0], "subject": fields[1], "relation": fields[2], "object": fields[3]})
        else:
            raise ValueError(f"{path}:{number}: expected 'sentence | subject | relation | object', got {line!r}")
    return entries


def head(phrase: str) -> str:
    """The head noun of a phrase: its last word; for "A of B" the last word of A, unless A is a quantity or
    a framing (`QUANTITY_WORDS`: "a couple of horses", "a view of a statue"), then B's head."""
    first, _, rest = phrase.partition(" of ")
    if rest and first.split()[-1] in QUANTITY_WORDS:
        return head(rest)
    return first.split()[-1]


def heads(text: str) -> str:
    """An `outcome`/`expected` string with its subject and object phrases cut to their head nouns."""
    if text.startswith("!"):
        return text
    subject, relation, obj = text.split(" | ")
    return f"{head(subject)} | {relation} | {head(obj)}"


def evaluate_real_style(backend: str, entries: list[dict]) -> dict:
    """Head noun + relation accuracy (and whole-phrase accuracy) of one backend on a real-style set."""
    results = [(entry, expected(entry), outcome(entry["sentence"], backend)) for entry in entries]
    goals = [(want, got) for entry, want, got in results if "error" not in entry]
    errors = [(want, got) for entry, want, got in results if "error" in entry]
    scores = {
        "head noun + relation": (sum(heads(w) == heads(g) for _, w, g in results), len(results)),
        "goals (heads)": (sum(heads(w) == heads(g) for w, g in goals), len(goals)),
        "goals (whole phrases)": (sum(w == g for w, g in goals), len(goals)),
        "errors": (sum(w == g for w, g in errors), len(errors)),
    }
    failures = [(e["sentence"], w, g) for e, w, g in results if heads(w) != heads(g)]
    return {"scores": scores, "failures": failures}


def load_public(path: Path) -> list[dict]:
    """Entries of a public set: ``sentence | expectation @ source`` (see its README)."""
    entries = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        body, _, source = line.rpartition(" @ ")
        sentence, _, expectation = body.partition(" | ")
        if expectation == "!parse" or expectation.startswith("!unsupported"):
            entries.append({"sentence": sentence, "goals": [], "source": source})
            continue
        goals = []
        for part in expectation.split(" ; "):
            fields = [field.strip() for field in part.split("|")]
            if len(fields) != 3 or not source:
                raise ValueError(f"{path}:{number}: expected 'sentence | subject | relation | object @ source'")
            goals.append(Goal(*fields))
        entries.append({"sentence": sentence, "goals": goals, "source": source})
    return entries


def parsed_goals(sentence: str, backend: str) -> list[Goal]:
    """Every goal the parser reads in a sentence (none when it refuses it)."""
    return [parsed.goal for parsed in parsed_all(sentence, backend)]


def parsed_all(sentence: str, backend: str) -> list:
    """Every parse (`ParsedGoal`) the parser reads in a sentence (none when it refuses it)."""
    try:
        return parse_all(sentence, backend)
    except ParseError:
        return []


def _goal_heads(goals: list[Goal]) -> list[tuple[str, str, str]]:
    return [(head(goal.subject), goal.relation, head(goal.object)) for goal in goals]


def evaluate_public(backend: str, entries: list[dict]) -> dict:
    """Head noun + relation accuracy of one backend on a public set, and the goals it mislabels."""
    started, cpu = time.perf_counter(), time.process_time()
    parses = [(entry, parsed_all(entry["sentence"], backend)) for entry in entries]
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    results = [(entry, [parsed.goal for parsed in got]) for entry, got in parses]
    rows = [(entry, _goal_heads(entry["goals"]), _goal_heads(got)) for entry, got in results]
    # What a pipeline that drops unsure parses (`narrated ingest`) keeps: goals at or above UNSURE.
    sure = [(p, entry) for entry, got in parses for p in got if p.confidence >= UNSURE]
    sure_wrong = sum(_goal_heads([p.goal])[0] not in _goal_heads(entry["goals"]) for p, entry in sure)
    with_goals = [(want, got) for entry, want, got in rows if entry["goals"]]
    without = [(want, got) for entry, want, got in rows if not entry["goals"]]
    returned = sum(len(got) for _, _, got in rows)
    wrong = sum(sum(goal not in want for goal in got) for _, want, got in rows)
    scores = {
        "head noun + relation": (sum(want == got for _, want, got in rows), len(rows)),
        "goals": (sum(want == got for want, got in with_goals), len(with_goals)),
        "refusals": (sum(not got for _, got in without), len(without)),
        "mislabelled goals": (wrong, returned),
        "mislabelled sure goals": (sure_wrong, len(sure)),
    }
    failures = [(e["sentence"], want, got) for e, want, got in rows if want != got]
    by_source: dict[str, list[int]] = {}
    for entry, want, got in rows:
        tally = by_source.setdefault(entry["source"].split(":")[0], [0, 0])
        tally[0] += want == got
        tally[1] += 1
    return {
        "scores": scores,
        "failures": failures,
        "ms_per_utterance": 1000 * seconds / len(entries),
        "cpu_ms_per_utterance": 1000 * cpu / len(entries),
        "by_source": {source: tuple(tally) for source, tally in by_source.items()},
    }


def report_public(name: str, backends: list[str], show_failures: bool) -> None:
    path = PUBLIC[name]
    entries = load_public(path)
    print(f"{name}: {path.relative_to(DATA.parents[2])} ({len(entries)} sentences copied from public datasets)")
    _print_reports(backends, lambda backend: evaluate_public(backend, entries), "", show_failures)


def report_real_style(name: str, backends: list[str], show_failures: bool) -> None:
    path = REAL_STYLE[name]
    entries = load_real_style(path)
    print(f"{name}: {path.relative_to(DATA.parents[2])} ({len(entries)} instructions)")
    _print_reports(backends, lambda backend: evaluate_real_style(backend, entries), "", show_failures)


def _print_reports(backends: list[str], evaluate_backend, label: str, show_failures: bool) -> None:
    """One line of scores per backend (`label` before them), and each failure when asked."""
    for backend in backends:
        try:
            report = evaluate_backend(backend)
        except ImportError as error:
            print(f"  {backend}: unavailable ({error})")
            continue
        parts = [f"{name} {hit}/{n} = {hit / n:.1%}" for name, (hit, n) in report["scores"].items() if n]
        speed = ""
        if "ms_per_utterance" in report:  # CPU time too: the wall time depends on the machine's other load
            speed = f"; {report['ms_per_utterance']:.2f} ms/utterance ({report['cpu_ms_per_utterance']:.2f} ms CPU)"
        print(f"  {backend}: {label}" + "; ".join(parts) + speed)
        if len(report.get("by_source", {})) > 1:
            print("      by source: " + "; ".join(f"{s} {hit}/{n}" for s, (hit, n) in report["by_source"].items()))
        if show_failures:
            for sentence, want, got in report["failures"]:
                print(f"      {sentence!r}\n          expected {want}\n          got      {got}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=["rule", "spacy"])
    parser.add_argument(
        "--sets",
        nargs="+",
        choices=["fixture", *REAL_STYLE, *PUBLIC],
        default=["fixture", "tuning"],
        help="what to score (the held-out and fresh sets only when named)",
    )
    parser.add_argument("--show-failures", action="store_true")
    args = parser.parse_args(argv)
    print(f"command: python benchmarks/parser_accuracy.py {' '.join(sys.argv[1:])}".rstrip())
    missed = report_fixture(args.backends, args.show_failures) if "fixture" in args.sets else []
    for name in REAL_STYLE:
        if name in args.sets:
            report_real_style(name, args.backends, args.show_failures)
    for name in PUBLIC:
        if name in args.sets:
            report_public(name, args.backends, args.show_failures)
    for backend, accuracy in missed:
        print(f"below target: {backend} {accuracy:.1%} < {FIXTURE_TARGETS[backend]:.0%} exact on the fixture's goals")
    return 1 if missed else 0


def report_fixture(backends: list[str], show_failures: bool) -> list[tuple[str, float]]:
    """Print the fixture scores; return the (backend, goal accuracy) of those below `FIXTURE_TARGETS`."""
    entries = load_fixture()
    print(f"fixture: {FIXTURE.relative_to(FIXTURE.parents[3])} ({len(entries)} utterances)")
    reports = {}

    def evaluate_backend(backend: str) -> dict:
        reports[backend] = evaluate(backend, entries)
        return reports[backend]

    _print_reports(backends, evaluate_backend, "exact match ", show_failures)
    missed = []
    for backend, report in reports.items():
        goals = [report["scores"][f"goals, {style}"] for style in ("template", "free-form", "held-out")]
        accuracy = sum(hit for hit, _ in goals) / max(1, sum(n for _, n in goals))
        if backend in FIXTURE_TARGETS and accuracy < FIXTURE_TARGETS[backend]:
            missed.append((backend, accuracy))
    return missed


if __name__ == "__main__":
    sys.exit(main())
