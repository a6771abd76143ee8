"""The report's comparison columns: verdicts against the paper, the reference run's slot (absent or shipped)."""

from __future__ import annotations

import json

import pytest

from narrated.errors import ConfigError
from narrated.report import reference as ref
from narrated.report.html import Table
from narrated.report.reference import (
    REFERENCE_RUN,
    TABLE2,
    TABLE2B,
    ReferenceRun,
    compare,
    leading_number,
    load_reference,
    reference_json,
    verdict,
)
from narrated.report.summary import reference_line, table1, with_verdicts


def test_compare_within_the_tolerance_is_at_and_names_the_columns_below():
    paper = {"seen": 0.71, "unseen": 0.27}
    assert compare({"seen": 0.72, "unseen": 0.25}, paper) == "at the paper"
    assert compare({"seen": 0.90, "unseen": 0.80}, paper) == "above the paper"
    assert compare({"seen": 0.90, "unseen": 0.27}, paper) == "at or above the paper"
    assert compare({"seen": 0.05, "unseen": 0.06}, paper) == "below the paper"
    assert compare({"seen": 0.90, "unseen": 0.10}, paper, "the reference") == "below the reference on unseen"
    assert compare({"seen": 0.9}, {"other": 0.5}) == ""


def test_verdicts_say_the_budget_and_the_comparison():
    paper = {"seen": 0.71, "unseen": 0.40}
    smoke = verdict("quick", {"seen": 0.03, "unseen": 0.04}, paper, None, False)
    assert smoke == "quick budget: smoke, below the paper; not the measurement; no reference run shipped"
    assert verdict("quick", {"seen": 0.95, "unseen": 0.9}, paper, None, False).startswith("quick budget: above the")
    assert verdict("full", {"seen": 0.72, "unseen": 0.41}, paper, None, True) == "full budget: at the paper"
    shipped = verdict("quick", {"seen": 0.03, "unseen": 0.04}, paper, {"seen": 0.91, "unseen": 0.87}, True)
    assert shipped.endswith("; reference 0.91 / 0.87, above the paper")
    assert "the paper has no such row" in verdict("quick", {"in": 0.5}, None, None, False)


def test_leading_number_reads_the_cells_the_tables_print():
    assert leading_number("0.840 ± 0.010") == 0.84
    assert leading_number("0.850 (1 seed)") == 0.85
    assert leading_number(0.5) == 0.5
    assert leading_number("–") is None and leading_number("-") is None


def test_no_reference_is_shipped_yet_and_the_page_says_so():
    # When a reference run is shipped, this test is the one to change: the page then draws it.
    assert not REFERENCE_RUN.exists() and load_reference() is None
    assert "No reference run is shipped" in reference_line(None)


def _table2() -> Table:
    header = ["policy", "seen", "unseen", "paper seen", "paper unseen", "seeds", "train s", "peak RSS GB"]
    return Table(header, [["ObjectPolicyNet(R_d)", "0.850 (1 seed)", "0.900 (1 seed)", "0.88", "0.5", "1", "9", "1"],
                          ["RGBPolicyNet(R_d)", "0.030 (1 seed)", "0.040 (1 seed)", "0.71", "0.4", "1", "9", "1"],
                          ["ObjectPolicyNet(R_gt, binary)", "0.950 (1 seed)", "0.900 (1 seed)", "-", "-", "1", "9",
                           "1"]], "Table 2")


def _reference(tmp_path) -> ReferenceRun:
    run = {"format_version": ref.REFERENCE_VERSION, "command": "narrated reproduce --full", "commit": "abc1234",
           "date": "2026-12-18", "machine": "2 cores", "seeds": [0, 1, 2], "wall_s": 5000.0,
           "cells": {TABLE2: {"RGBPolicyNet(R_d)": {"seen": 0.91, "unseen": 0.87}},
                     TABLE2B: {"ObjectPolicyNet, six relations (R_d) | seen": {"in": 0.99, "average": 0.98}},
                     ref.TABLE1_SEEN: {"HardNeg": {"in": 0.97, "avg": 0.96}}}}
    path = tmp_path / "reference_run.json"
    path.write_text(json.dumps(run))
    return load_reference(path)


def test_table2_gets_a_verdict_per_row_and_the_reference_beside_when_shipped(tmp_path):
    plain = with_verdicts(_table2(), "quick", None)
    assert plain.header[-1] == "verdict" and "reference seen / unseen" not in plain.header
    verdicts = [row[-1] for row in plain.rows]
    assert verdicts[0].startswith("quick budget: at or above the paper")  # 0.85 vs 0.88 is within 0.03
    assert verdicts[1].startswith("quick budget: smoke, below the paper")
    assert "the paper has no such row" in verdicts[2]
    assert [row[1] for row in plain.rows] == [row[1] for row in _table2().rows]  # its own cells stay
    shipped = with_verdicts(_table2(), "quick", _reference(tmp_path))
    column = shipped.header.index("reference seen / unseen")
    assert [row[column] for row in shipped.rows] == ["–", "0.91 / 0.87", "–"]
    assert shipped.rows[1][-1].endswith("reference 0.91 / 0.87, above the paper")


def test_table2b_and_table1_draw_the_reference_rows(tmp_path):
    reference = _reference(tmp_path)
    header = ["policy", "split", "in", "on", "average", "seeds"]
    table = Table(header, [["ObjectPolicyNet, six relations (R_d)", "seen", "0.950", "0.900", "0.925", "1"]])
    shown = with_verdicts(table, "quick", reference)
    assert shown.rows[0][-2] == "0.99 / – / 0.98"
    assert shown.rows[0][-1] == "quick budget (the paper has no such row); reference 0.99 / 0.98"
    rows = [{"model": "HardNeg", "split": "seen", "relation": "in", "mean": 0.9, "std": 0.0, "values": [0.9]},
            {"model": "HardNeg", "split": "seen", "relation": "avg", "mean": 0.9, "std": 0.0, "values": [0.9]}]
    seen = table1(rows, "seen", {"HardNeg": {"in": 0.95, "avg": 0.92}}, "quick", reference)
    assert [row[0] for row in seen.rows] == ["HardNeg", "paper: HardNeg", "reference: HardNeg"]
    assert seen.rows[0][-1] == ("quick budget: smoke, below the paper on in; not the measurement; reference 0.97 / "
                                "0.96, at or above the paper")


def test_a_reference_file_of_another_format_is_refused_with_what_to_do(tmp_path):
    path = tmp_path / "reference_run.json"
    path.write_text(json.dumps({"format_version": 99}))
    with pytest.raises(ConfigError, match="benchmarks/reference_run.py"):
        load_reference(path)
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_reference(path)


def test_reference_json_reads_a_runs_stage_records(tmp_path):
    stages = tmp_path / "stages"
    records = {
        "rewards": {"rows": [{"model": "HardNeg", "split": "unseen", "relation": "in", "mean": 0.9}]},
        "policies": {"tables": [{"header": _table2().header, "rows": _table2().rows, "caption": ""}]},
    }
    for name, results in records.items():
        (stages / name).mkdir(parents=True)
        (stages / name / "stage.json").write_text(json.dumps({"wall_s": 60.0, "results": results}))
    made = reference_json(tmp_path, "narrated reproduce --full", "abc", "2026-12-18", "2 cores", [0, 1, 2])
    assert made["wall_s"] == 120.0 and made["cells"][ref.TABLE1_UNSEEN] == {"HardNeg": {"in": 0.9}}
    assert made["cells"][TABLE2]["RGBPolicyNet(R_d)"] == {"seen": 0.03, "unseen": 0.04}
    (tmp_path / "reference_run.json").write_text(json.dumps(made))
    assert load_reference(tmp_path / "reference_run.json").row(TABLE2, "ObjectPolicyNet(R_d)")["seen"] == 0.85
