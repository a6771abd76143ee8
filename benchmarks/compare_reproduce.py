"""Compare the measured tables of two `narrated reproduce` output folders (e.g. before and after a refactor).

    python benchmarks/compare_reproduce.py OUT_BEFORE OUT_AFTER

Reads each folder's ``stages/*/stage.json`` and compares what the stages measured: the data stage's counts,
Table 1 (every model, split and relation), the bias sweep, Table 2 and Table 2b (every cell's value; the
cell formats, the row order and the wall-time columns may differ) and the outcome of each recorded
rollout. Prints ``same``/``DIFF`` per part and ``ALL SAME`` or ``DIFFERENT``; exits 1 when they differ.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _results(root: Path, stage: str) -> dict:
    return json.loads((root / "stages" / stage / "stage.json").read_text())["results"]


def _value(cell):
    """A cell's first number ('0.840 ± 0.000' and '0.840 (1 seed)' are the same value), else its text."""
    if isinstance(cell, int | float):
        return round(float(cell), 6)
    token = str(cell).split(" ")[0]
    try:
        return round(float(token), 6)
    except ValueError:
        return None if token in ("", "-") else str(cell)


def _rows(section: dict, columns: int | None) -> list:
    rows = []
    for table in section["tables"]:
        for row in table["rows"]:
            values = [_value(c) for c in row[:columns]]
            if isinstance(values[0], str):  # the ablation's name, as reproduce once spelled it
                values[0] = values[0].replace(", binary only)", ", binary)")
            rows.append(values)
    return sorted(rows, key=str)


def measured(root: Path) -> dict:
    """What the stages under `root` measured, in a form that does not depend on how it was printed."""
    data, rewards = _results(root, "data"), _results(root, "rewards")
    found = {"data": {k: data[k] for k in ("videos", "demonstrations", "success")},
             "table1": {f"{r['model']} / {r['split']} / {r['relation']}": r["mean"] for r in rewards["rows"]},
             "sweep": rewards["sweep"]}
    for stage, columns in (("policies", 6), ("relations", None)):  # Table 2: policy, seen, unseen, paper x2, seeds
        section = _results(root, stage)
        found[stage] = _rows(section, columns)
        found[f"{stage} rollouts"] = [caption for _, caption in section["videos"]]
    return found


def main() -> None:
    before, after = measured(Path(sys.argv[1])), measured(Path(sys.argv[2]))
    same = True
    for part in before:
        if before[part] == after[part]:
            print(f"same  {part}")
            continue
        same = False
        print(f"DIFF  {part}\n  before {before[part]}\n  after  {after[part]}")
    print("ALL SAME" if same else "DIFFERENT")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
