"""The reproduction report: gathers every stage's results into one HTML page (`narrated.report.html`)."""

from __future__ import annotations

import json
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from narrated.report.html import Section, Table, write_report
from narrated.report.results import DataResult, FiguresResult, RewardsResult, SectionResult

TABLE1_COLUMNS = ("in", "behind", "left of", "right of", "avg", "in front of", "on")
PACKAGES = ("narrated", "torch", "pybullet", "gymnasium", "stable-baselines3", "numpy", "pyarrow", "imageio-ffmpeg")


def versions() -> dict[str, str]:
    """Versions of Python and the packages the results depend on."""
    found = {"python": platform.python_version(), "platform": platform.platform()}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def table1(rows: list[dict], split: str, paper: dict[str, dict[str, float]] | None = None) -> Table:
    """Table 1 for one split: mean ± std per model and relation, with the paper's rows (seen only)."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    body = []
    for model in models:
        cells = []
        for column in TABLE1_COLUMNS:
            match = [r for r in rows if r["model"] == model and r["split"] == split and r["relation"] == column]
            cells.append(_mean_std(match[0]) if match else "–")
        body.append([model, *cells])
        if paper and model in paper:
            body.append([f"paper: {model}", *[f"{paper[model][c]:.2f}" if c in paper[model] else "" for c in
                                              TABLE1_COLUMNS]])
    return Table(["model", *TABLE1_COLUMNS], body, f"Reward detector accuracy, {split} objects (mean ± std over seeds)")


def _mean_std(row: dict) -> str:
    """"mean ± std" over seeds, or the value and "(1 seed)" where one seed gives no spread to show."""
    if len(row.get("values", ())) == 1:
        return f"{row['mean']:.3f} (1 seed)"
    return f"{row['mean']:.3f} ± {row['std']:.3f}"


def stage_walls(stages_folder: Path) -> list[list]:
    """(stage, wall seconds) of every finished stage under `stages_folder`."""
    rows = []
    for record_path in sorted(stages_folder.glob("*/stage.json")):
        record = json.loads(record_path.read_text())
        rows.append([record_path.parent.name, f"{record['wall_s']:.1f}"])
    return rows


def build_report(inputs: dict[str, Any], stages_folder: Path, mode: str, seed: int, report_folder: Path) -> Path:
    """Write ``report_folder/index.html`` from the stages' results (`narrated.report.results`) by name."""
    from narrated.reward.evaluation import PAPER_TABLE1

    figures: FiguresResult = inputs["figures"]
    sections = [_data_section(inputs["data"]), _rewards_section(inputs["rewards"], PAPER_TABLE1),
                Section("Figures", images=[(Path(p), Path(p).stem.replace("_", " ")) for p in figures.figures])]
    sections.append(_policies_section(inputs["policies"]))
    if "relations" in inputs:
        sections.append(_policies_section(inputs["relations"], "Table 2b — one policy for all six relations"))
    sections.append(_provenance_section(stages_folder, mode, seed))
    subtitle = (f"Mode: {mode}. " + ("Budgets are smaller than the paper's; see each section's notes."
                                     if mode == "quick" else "The paper's budgets."))
    return write_report(report_folder, "narrated — Reward Learning from Narrated Demonstrations, reproduced",
                        sections, subtitle)


def _data_section(data: DataResult) -> Section:
    section = Section("Narrated demonstrations")
    section.text.append(
        f"{data.videos} simulated narrated videos, {data.demonstrations} demonstrations; "
        f"{data.success} of them ({data.success / max(1, data.demonstrations):.1%}) end in the narrated "
        "relation by the ground-truth rule."
    )
    section.videos.append((Path(data.example_video), "The first training video"))
    section.code.append("\n".join(data.example_narration))
    return section


def _rewards_section(rewards: RewardsResult, paper) -> Section:
    section = Section("Table 1 — visual reward detectors")
    section.tables += [table1(rewards.rows, "seen", paper), table1(rewards.rows, "unseen")]
    if rewards.sweep:
        columns = [c for c in TABLE1_COLUMNS if c in rewards.sweep[0]]
        section.tables.append(Table(["bias strength", "seed", *columns],
                                    [[r["bias"], r["seed"], *[r[c] for c in columns]] for r in rewards.sweep],
                                    "Pretrained accuracy (seen objects) against the static set's bias strength"))
    if Path(rewards.table_png).is_file():
        section.images.append((Path(rewards.table_png), "Table 1 as a figure"))
    return section


def _policies_section(policies: SectionResult,
                      title: str = "Table 2 — instructable pick-and-place policies") -> Section:
    section = Section(title)
    section.notes += policies.notes
    section.tables += policies.tables
    section.images += [(Path(p), caption) for p, caption in policies.images]
    section.videos += [(Path(p), caption) for p, caption in policies.videos]
    return section


def _provenance_section(stages_folder: Path, mode: str, seed: int) -> Section:
    section = Section("How this was made")
    section.code.append(f"narrated reproduce --budget {mode} --seed {seed}\n(python {' '.join(sys.argv[1:]) or '-'})")
    section.tables.append(Table(["stage", "wall time (s)"], stage_walls(stages_folder), "Wall time of each stage"))
    section.tables.append(Table(["package", "version"], [[k, v] for k, v in versions().items()], "Versions"))
    return section
