"""The reproduction report: gathers every stage's results into one HTML page (`narrated.report.html`)."""

from __future__ import annotations

import json
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from narrated.goals import RELATIONS
from narrated.report.html import Section, Table, write_report
from narrated.report.reference import (
    REFERENCE_RUN,
    TABLE1_SEEN,
    TABLE1_UNSEEN,
    TABLE2,
    TABLE2B,
    ReferenceRun,
    leading_number,
    load_reference,
    verdict,
)
from narrated.report.results import (
    QUALITY_MODELS,
    QUALITY_SCRATCH,
    QUALITY_SHIPPED,
    DataResult,
    FiguresResult,
    QualityResult,
    RewardsResult,
    SectionResult,
)

TABLE1_COLUMNS = ("in", "behind", "left of", "right of", "avg", "in front of", "on")
#: Captions of the figures stage's figures, by file stem.
FIGURE_CAPTIONS = {
    "retrieval": "Fig. 4: the top-5 of 75 images of an orange and a bowl per relation, Pretrained and HardNeg, "
                 "ranked by score - predicted threshold, the quantity the reward decides by (for one sentence the "
                 "same order as the raw score); red frames are wrong",
    "attention": "Fig. 5: BiLSTM attention over the words of sentences no training set contains",
    "score_over_time": "Fig. 6: score - predicted threshold over the frames of a test video, per utterance",
}
#: Issue 21's target for Fig. 4: top-5 precision at least this for every relation.
FIG4_TARGET = 0.95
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


def table1(rows: list[dict], split: str, paper: dict[str, dict[str, float]] | None = None, mode: str = "quick",
           reference: ReferenceRun | None = None) -> Table:
    """Table 1 for one split: mean ± std per model and relation and a verdict per model (`reference.verdict`),
    with the paper's rows (seen only) and the reference run's (where one is shipped) beneath each model."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    table = TABLE1_SEEN if split == "seen" else TABLE1_UNSEEN
    body = []
    for model in models:
        cells, measured = [], {}
        for column in TABLE1_COLUMNS:
            match = [r for r in rows if r["model"] == model and r["split"] == split and r["relation"] == column]
            cells.append(_mean_std(match[0]) if match else "–")
            if match:
                measured[column] = float(match[0]["mean"])
        theirs = (paper or {}).get(model)
        ours = reference.row(table, model) if reference else None
        body.append([model, *cells, verdict(mode, measured, theirs, ours, reference is not None)])
        if theirs:
            body.append([f"paper: {model}", *[f"{theirs[c]:.2f}" if c in theirs else "" for c in TABLE1_COLUMNS], ""])
        if ours:
            body.append([f"reference: {model}", *[f"{ours[c]:.3f}" if c in ours else "" for c in TABLE1_COLUMNS], ""])
    return Table(["model", *TABLE1_COLUMNS, "verdict"], body,
                 f"Reward detector accuracy, {split} objects (mean ± std over seeds)")


def with_verdicts(table: Table, mode: str, reference: ReferenceRun | None) -> Table:
    """A policy stage's table (Table 2 or Table 2b, told apart by their headers) with the reference run's cells
    beside this run's (where one is shipped) and a verdict column (`reference.verdict`): the paper's cells are
    Table 2's own "paper seen" / "paper unseen" columns; Table 2b has none in the paper."""
    header = list(table.header)
    if "paper seen" in header:
        kind, columns = TABLE2, ["seen", "unseen"]
        paper_of = {c: header.index(f"paper {c}") for c in columns}
    elif "split" in header:
        kind, columns, paper_of = TABLE2B, [c for c in (*RELATIONS, "average") if c in header], {}
    else:
        return table
    rows = []
    for row in table.rows:
        name = row[0] if kind == TABLE2 else f"{row[0]} | {row[header.index('split')]}"
        measured = {c: v for c in columns if (v := leading_number(row[header.index(c)])) is not None}
        paper = {c: v for c, i in paper_of.items() if (v := leading_number(row[i])) is not None} or None
        ours = reference.row(kind, name) if reference else None
        extra = [" / ".join(f"{ours[c]:.2f}" if c in ours else "–" for c in columns) if ours else "–"] \
            if reference else []
        rows.append([*row, *extra, verdict(mode, measured, paper, ours, reference is not None)])
    extra_header = [f"reference {' / '.join(columns) if kind == TABLE2 else '(' + ' / '.join(columns) + ')'}"] \
        if reference else []
    return Table([*header, *extra_header, "verdict"], rows, table.caption)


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
    reference = load_reference()
    sections = [_data_section(inputs["data"]), _rewards_section(inputs["rewards"], PAPER_TABLE1, mode, reference),
                Section("Figures", images=[(Path(p), FIGURE_CAPTIONS.get(Path(p).stem, Path(p).stem.replace("_", " ")))
                                           for p in figures.figures])]
    if "quality" in inputs:
        sections.append(_quality_section(inputs["quality"], mode))
    sections.append(_policies_section(inputs["policies"], mode, reference))
    if "relations" in inputs:
        sections.append(_policies_section(inputs["relations"], mode, reference,
                                          "Table 2b — one policy for all six relations"))
    sections.append(_provenance_section(stages_folder, mode, seed))
    subtitle = (f"Mode: {mode}. " + ("Budgets are smaller than the paper's; see each section's notes."
                                     if mode == "quick" else "The paper's budgets.") + " " + reference_line(reference))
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


def reference_line(reference: ReferenceRun | None) -> str:
    """What the page says of the reference run: which one its reference cells come from, or that there is none."""
    if reference is None:
        return (f"No reference run is shipped in this package ({REFERENCE_RUN.name} is absent): each row's verdict "
                "compares this run with the paper alone.")
    return f"Reference cells come from the shipped {reference.describe()}."


def _rewards_section(rewards: RewardsResult, paper, mode: str = "quick",
                     reference: ReferenceRun | None = None) -> Section:
    section = Section("Table 1 — visual reward detectors")
    section.tables += [table1(rewards.rows, "seen", paper, mode, reference),
                       table1(rewards.rows, "unseen", None, mode, reference)]
    if rewards.sweep:
        columns = [c for c in TABLE1_COLUMNS if c in rewards.sweep[0]]
        section.tables.append(Table(["bias strength", "seed", *columns],
                                    [[r["bias"], r["seed"], *[r[c] for c in columns]] for r in rewards.sweep],
                                    "Pretrained accuracy (seen objects) against the static set's bias strength"))
    if Path(rewards.table_png).is_file():
        section.images.append((Path(rewards.table_png), "Table 1 as a figure"))
    return section


def _quality_section(quality: QualityResult, mode: str) -> Section:
    """The reward-quality benchmark's tables (published anchors beside), the Fig. 4 top-5 line and its figures."""
    section = Section("Reward quality — the learned reward measured as reward models are measured today")
    if mode == "quick":
        section.notes.append(
            f"Quick budget: held-out sets of {quality.videos} teacher video(s) per split, {quality.per_relation} "
            f"near-miss rows per relation and {quality.rollouts} rollouts per policy kind (the full run: 6, 100 and "
            "60): a relation's value rests on a few demonstrations.")
    sets = "; ".join(f"{split}: {c['demonstrations']} demonstrations, {c['near_miss']} near-miss rows, "
                     f"{c['rollouts']} rollouts" for split, c in quality.sets.items())
    seeds = len(quality.checkpoints[QUALITY_SCRATCH])
    section.text.append(
        f"Measured by `narrated benchmark reward-quality` on held-out test sets no training used ({sets}), for "
        f"this run's HardNeg-from-scratch checkpoint{'s' if seeds > 1 else ''} (the shipped recipe; {seeds} "
        f"training seed{'s, mean ± half range' if seeds > 1 else ''}) and the shipped checkpoint. VOC: Spearman rho "
        "of a per-frame signal (the decision margin score - threshold, or the progress head) against frame order "
        "over each demonstration; Pearson r: against the simulator's progress toward the relation; preference: the "
        "true sentence above counterfactual ones on the final frame; near-miss precision and recall: the binary "
        "reward on clear positives and on subjects 1-6 cm outside the relation; Kendall tau: the learned return "
        "against the rule's graded outcome over trained, partly trained and random rollouts of the shipped policy; "
        "Fig. 4 top-5: the paper's 75-image pool ranked by score - threshold.")
    section.text.append(
        "The last column holds other reward models' published figures, which were measured on other data (their "
        "robots, tasks, cameras and videos, not these): they show the range each metric takes in the field, not a "
        "comparison on the same data.")
    section.text.append(fig4_line(quality))
    section.tables += [quality.tables[name] for name in (QUALITY_SCRATCH, QUALITY_SHIPPED) if name in quality.tables]
    section.images += [(Path(p), caption) for p, caption in quality.images]
    return section


def fig4_line(quality: QualityResult) -> str:
    """Fig. 4 top-5 precision per relation of each measured model (mean ± half range over its checkpoints), and
    whether every checkpoint reaches `FIG4_TARGET` on every relation."""
    parts = []
    for name in (m for m in QUALITY_MODELS if m in quality.retrieval):
        values = quality.retrieval[name]
        cells = ", ".join(f"{relation} {_spread(values[relation])}" for relation in RELATIONS if relation in values)
        short = [relation for relation in RELATIONS if relation in values and min(values[relation]) < FIG4_TARGET]
        verdict = "target met" if not short else f"below the target for {', '.join(short)}"
        parts.append(f"{name}: {cells} ({verdict})")
    return (f"Fig. 4 top-5 precision per relation, ranked by score - predicted threshold, the quantity the reward "
            f"decides by (target ≥ {FIG4_TARGET:.2f} for every relation): " + "; ".join(parts) + ".")


def _spread(values: list[float]) -> str:
    """A value, or "mean ± half range" of several (one per checkpoint)."""
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{sum(values) / len(values):.2f} ± {(max(values) - min(values)) / 2:.2f}"


def _policies_section(policies: SectionResult, mode: str = "quick", reference: ReferenceRun | None = None,
                      title: str = "Table 2 — instructable pick-and-place policies") -> Section:
    section = Section(title)
    section.notes += policies.notes
    section.tables += [with_verdicts(table, mode, reference) for table in policies.tables]
    section.images += [(Path(p), caption) for p, caption in policies.images]
    section.videos += [(Path(p), caption) for p, caption in policies.videos]
    return section


def _provenance_section(stages_folder: Path, mode: str, seed: int) -> Section:
    section = Section("How this was made")
    section.code.append(f"narrated reproduce --budget {mode} --seed {seed}\n(python {' '.join(sys.argv[1:]) or '-'})")
    section.tables.append(Table(["stage", "wall time (s)"], stage_walls(stages_folder), "Wall time of each stage"))
    section.tables.append(Table(["package", "version"], [[k, v] for k, v in versions().items()], "Versions"))
    return section
