"""The HTML report: written from stage results, opened as a plain file in headless Chromium."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from narrated.report.html import Section, Table, write_report
from narrated.report.results import DataResult, FiguresResult, RewardsResult, SectionResult
from narrated.report.summary import build_report, table1


def _png(path: Path) -> Path:
    import imageio

    imageio.imwrite(path, (np.random.default_rng(0).random((20, 30, 3)) * 255).astype(np.uint8))
    return path


def _video(path: Path) -> Path:
    from narrated.demos.format import write_video

    write_video(path, [np.zeros((16, 16, 3), np.uint8)] * 5, fps=5)
    return path


def _rows():
    rows = []
    for model in ("Pretrained", "HardNeg"):
        for split in ("seen", "unseen"):
            for relation in ("in", "behind", "left of", "right of", "avg"):
                rows.append({"model": model, "split": split, "relation": relation, "mean": 0.5, "std": 0.01})
    return rows


def _fake_inputs(tmp_path: Path):
    stages = tmp_path / "stages"
    (stages / "report").mkdir(parents=True)
    (stages / "data").mkdir()
    (stages / "data" / "stage.json").write_text('{"wall_s": 12.5}')
    inputs = {
        "data": DataResult([], 1, 3, 3, str(_video(tmp_path / "v.mp4")), ["I am putting the duck in the box"]),
        "rewards": RewardsResult(_rows(), [{"bias": 0.0, "seed": 0, "in": 0.9, "avg": 0.8}], "",
                                 str(_png(tmp_path / "table1.png")), "", ""),
        "figures": FiguresResult([str(_png(tmp_path / "retrieval.png"))]),
        "policies": SectionResult([Table(["policy", "seen"], [["x", 0.9]])], ["smaller budget"],
                                  [[str(_png(tmp_path / "curves.png")), "learning curves"]], []),
    }
    return inputs, stages


def test_report_holds_tables_figures_and_provenance(tmp_path):
    inputs, stages = _fake_inputs(tmp_path)
    index = build_report(inputs, stages, "quick", 0, tmp_path / "report")
    page = index.read_text()
    assert page.count("<table>") >= 5
    assert "paper: HardNeg" in page and "torch" in page and "12.5" in page
    for source in re.findall(r'src="([^"]+)"', page):
        assert not source.startswith(("http", "/")), source
        assert (index.parent / source).is_file(), source


def test_table1_puts_the_paper_beside_the_measurements():
    table = table1(_rows(), "seen", {"HardNeg": {"in": 0.95, "avg": 0.92}})
    assert [row[0] for row in table.rows] == ["Pretrained", "HardNeg", "paper: HardNeg"]


def test_missing_asset_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_report(tmp_path, "t", [Section("s", images=[(tmp_path / "nope.png", "x")])])


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_report_renders_in_headless_chromium_as_a_plain_file(tmp_path):
    inputs, stages = _fake_inputs(tmp_path)
    index = build_report(inputs, stages, "quick", 0, tmp_path / "report")
    dom = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom", index.as_uri()],
        capture_output=True, text=True, timeout=120,
    ).stdout
    total = int(re.search(r'data-images-total="(\d+)"', dom).group(1))
    rendered = int(re.search(r'data-images-ok="(\d+)"', dom).group(1))
    assert total == 3 and rendered == total
    assert dom.count("<table>") >= 5 and "Table 1" in dom
