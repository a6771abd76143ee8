"""The reproduce report's comparison: the paper's cells, a shipped reference run's cells and a verdict per row.

A *reference run* is a finished ``narrated reproduce --full`` whose cells ship inside the package as
`REFERENCE_RUN` (``narrated/report/reference_run.json``), so that a quick run's page can show what the full
budget measured beside what the quick budget measured. `reference_json` makes that file's content from a
run's output folder (``benchmarks/reference_run.py`` writes it); `load_reference` reads it back, or gives None
while the package has none, and the page then says so. The quick run's own cells are never replaced: the
reference's are drawn beside them, named.

Cells are keyed ``{table: {row: {column: value}}}``: tables `TABLE1_SEEN`, `TABLE1_UNSEEN` (rows: the model,
columns: the relations and "avg"), `TABLE2` (rows: the policy, e.g. ``ObjectPolicyNet(R_d)``; columns
"seen", "unseen") and `TABLE2B` (rows: ``"<policy> | <split>"``, columns: the relations and "average").
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from narrated.errors import ConfigError
from narrated.goals import RELATIONS

#: The shipped reference run of ``narrated reproduce --full`` (absent until one is shipped).
REFERENCE_RUN = Path(__file__).with_name("reference_run.json")
#: Format of the reference file; a file of another version is refused with what to do.
REFERENCE_VERSION = 1
#: Two success rates or accuracies closer than this count as equal ("at the paper").
TOLERANCE = 0.03

TABLE1_SEEN, TABLE1_UNSEEN, TABLE2, TABLE2B = "table1 seen", "table1 unseen", "table2", "table2b"

Cells = dict[str, float]


@dataclass(frozen=True)
class ReferenceRun:
    """A shipped reference run: how it was made and its cells (`reference_json`'s content)."""

    command: str
    commit: str
    date: str
    machine: str
    seeds: list[int]
    wall_s: float
    cells: dict[str, dict[str, Cells]] = field(default_factory=dict)
    format_version: int = REFERENCE_VERSION

    def row(self, table: str, row: str) -> Cells | None:
        """The reference's cells of one row, or None where it has no such row."""
        return self.cells.get(table, {}).get(row)

    def describe(self) -> str:
        """One line: the command, commit, date, machine, seeds and wall time."""
        return (f"reference run: `{self.command}` at commit {self.commit} on {self.date} ({self.machine}; seeds "
                f"{', '.join(map(str, self.seeds))}; {self.wall_s / 60:.0f} min)")


def load_reference(path: Path = REFERENCE_RUN) -> ReferenceRun | None:
    """The reference run at `path`, or None if there is none (the package ships none yet)."""
    if not Path(path).is_file():
        return None
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise ConfigError(f"{path}: the reference run cannot be read ({error}); rewrite it with "
                          "benchmarks/reference_run.py or delete it") from None
    if data.get("format_version") != REFERENCE_VERSION:
        raise ConfigError(f"{path}: reference run format {data.get('format_version')!r}, this narrated reads "
                          f"{REFERENCE_VERSION}; rewrite it with benchmarks/reference_run.py")
    return ReferenceRun(**data)


# -- verdicts ---------------------------------------------------------------------------------------------


def compare(measured: Cells, against: Cells, name: str = "the paper") -> str:
    """How `measured` stands against `against` (called `name`) over their shared columns: "above", "at" (every
    cell within `TOLERANCE`), "at or above", or "below" (naming the columns where it is, unless it is all of
    them); "" when they share no column."""
    shared = [c for c in against if c in measured]
    if not shared:
        return ""
    below = [c for c in shared if measured[c] < against[c] - TOLERANCE]
    if below:
        return f"below {name}" + ("" if len(below) == len(shared) else f" on {', '.join(below)}")
    above = [c for c in shared if measured[c] > against[c] + TOLERANCE]
    return f"{'above' if len(above) == len(shared) else 'at or above' if above else 'at'} {name}"


def verdict(mode: str, measured: Cells, paper: Cells | None, reference: Cells | None,
            has_reference: bool) -> str:
    """The one-line verdict of a row: the budget it ran at, how it stands against the paper, and the reference
    run's cells beside (or that the package ships no reference run).

    Args:
        mode: "quick" or "full".
        measured: this run's cells of the row, by column.
        paper: the paper's cells of the row (None: the paper has no such row).
        reference: the reference run's cells of the row (None: none).
        has_reference: whether a reference run is shipped at all.
    """
    parts = []
    versus = compare(measured, paper) if paper else ""
    if mode == "quick":
        if not paper:
            parts.append("quick budget (the paper has no such row)")
        elif versus.startswith("below"):
            parts.append(f"quick budget: smoke, {versus}; not the measurement")
        else:
            parts.append(f"quick budget: {versus}")
    else:
        parts.append(f"full budget: {versus}" if versus else "full budget (the paper has no such row)")
    if reference:
        cells = " / ".join(f"{reference[c]:.2f}" for c in measured if c in reference)
        against = compare(reference, paper) if paper else ""
        parts.append(f"reference {cells}" + (f", {against}" if against else ""))
    elif not has_reference:
        parts.append("no reference run shipped")
    return "; ".join(parts)


def leading_number(cell: Any) -> float | None:
    """The value a table cell starts with ("0.840 ± 0.010", "0.85 (1 seed)", 0.9), or None ("–", "-")."""
    if isinstance(cell, int | float):
        return float(cell)
    found = re.match(r"\s*(-?\d+(?:\.\d+)?)", str(cell))
    return float(found.group(1)) if found else None


# -- making a reference file from a run -------------------------------------------------------------------


def run_cells(stages_folder: Path) -> dict[str, dict[str, Cells]]:
    """The cells of a reproduce run's Table 1, Table 2 and Table 2b, from its ``stages/*/stage.json``."""
    def results(name: str) -> dict | None:
        path = Path(stages_folder) / name / "stage.json"
        return json.loads(path.read_text(encoding="utf-8"))["results"] if path.is_file() else None

    cells: dict[str, dict[str, Cells]] = {}
    rewards = results("rewards")
    if rewards:
        for split, table in (("seen", TABLE1_SEEN), ("unseen", TABLE1_UNSEEN)):
            for row in rewards["rows"]:
                if row["split"] == split:
                    cells.setdefault(table, {}).setdefault(row["model"], {})[row["relation"]] = float(row["mean"])
    for stage, table in (("policies", TABLE2), ("relations", TABLE2B)):
        found = results(stage)
        for shown in (found or {}).get("tables", []):
            header = shown["header"]
            columns = ["seen", "unseen"] if table == TABLE2 else [*RELATIONS, "average"]
            for row in shown["rows"]:
                name = row[0] if table == TABLE2 else f"{row[0]} | {row[header.index('split')]}"
                values = {c: leading_number(row[header.index(c)]) for c in columns if c in header}
                cells.setdefault(table, {})[name] = {c: v for c, v in values.items() if v is not None}
    return cells


def reference_json(out: Path, command: str, commit: str, date: str, machine: str, seeds: list[int]) -> dict:
    """The content of a reference file for the reproduce run in `out` (its ``stages`` folder)."""
    walls = [json.loads(p.read_text(encoding="utf-8"))["wall_s"] for p in (Path(out) / "stages").glob("*/stage.json")]
    return {"format_version": REFERENCE_VERSION, "command": command, "commit": commit, "date": date,
            "machine": machine, "seeds": list(seeds), "wall_s": float(sum(walls)),
            "cells": run_cells(Path(out) / "stages")}
