"""Printing and writing the reward benchmark's tables (CSV, PNG, a rich console table)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from narrated.atomic import atomic_path, write_json
from narrated.goals import RELATIONS
from narrated.reward.evaluation import PAPER_TABLE1

COLUMNS = ("in", "behind", "left of", "right of", "avg", "in front of", "on")


def _cell(rows: list[dict], model: str, split: str, relation: str) -> dict | None:
    for row in rows:
        if row["model"] == model and row["split"] == split and row["relation"] == relation:
            return row
    return None


def print_tables(rows: list[dict], sweep: list[dict], config, elapsed: float) -> None:
    """Print Table 1 (seen, unseen) beside the paper's numbers, and the bias sweep."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    models = list(dict.fromkeys(row["model"] for row in rows))
    for split in ("seen", "unseen"):
        table = Table(title=f"Reward detector accuracy, {split} objects (mean ± std over {config.seeds} seeds; "
                            f"avg = in/behind/left/right)")
        table.add_column("model")
        for column in COLUMNS:
            table.add_column(column, justify="right")
        for model in models:
            cells = []
            for column in COLUMNS:
                cell = _cell(rows, model, split, column)
                cells.append("-" if cell is None else f"{cell['mean']:.3f} ± {cell['std']:.3f}")
            table.add_row(model, *cells)
            if split == "seen" and model in PAPER_TABLE1:
                paper = PAPER_TABLE1[model]
                table.add_row(f"  paper {model}", *[f"{paper[c]:.2f}" if c in paper else "" for c in COLUMNS],
                              style="dim")
        console.print(table)
    if sweep:
        table = Table(title="Pretrained accuracy (seen objects) vs static-set bias strength")
        table.add_column("bias")
        for column in COLUMNS:
            table.add_column(column, justify="right")
        for row in sweep:
            table.add_row(f"{row['bias']:.2f} (seed {row['seed']})",
                          *[f"{row[c]:.3f}" if c in row else "-" for c in COLUMNS])
        console.print(table)
    console.print(f"wall time {elapsed:.0f} s; results in {config.out}", markup=False)


def write_outputs(out: Path, rows: list[dict], sweep: list[dict], config, elapsed: float) -> None:
    """table.csv (long format), bias_sweep.csv, summary.json and table1.png."""
    with atomic_path(out / "table.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["model", "split", "relation", "mean", "std", "per_seed"])
        for row in rows:
            writer.writerow([row["model"], row["split"], row["relation"], f"{row['mean']:.4f}", f"{row['std']:.4f}",
                             json.dumps([round(v, 4) for v in row["values"]])])
    if sweep:
        keys = ["bias", "seed", *[r for r in RELATIONS if r in sweep[0]], "avg"]
        with atomic_path(out / "bias_sweep.csv") as tmp, open(tmp, "w", newline="") as handle:
            sweep_writer = csv.DictWriter(handle, fieldnames=keys, extrasaction="ignore")
            sweep_writer.writeheader()
            sweep_writer.writerows(sweep)
    config_record = {k: str(v) if isinstance(v, Path) else v for k, v in vars(config).items()}
    write_json(out / "summary.json", {"config": config_record, "wall_seconds": elapsed, "rows": rows,
                                      "bias_sweep": sweep})
    _plot_table(out / "table1.png", rows)


def _plot_table(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    models = list(dict.fromkeys(row["model"] for row in rows))
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    width = 0.8 / len(models)
    for ax, split in zip(axes, ("seen", "unseen"), strict=True):
        for index, model in enumerate(models):
            cells = [_cell(rows, model, split, c) for c in COLUMNS]
            means = [c["mean"] if c else np.nan for c in cells]
            stds = [c["std"] if c else 0 for c in cells]
            ax.bar(np.arange(len(COLUMNS)) + index * width, means, width, yerr=stds, label=model, capsize=2)
        ax.set_xticks(np.arange(len(COLUMNS)) + 0.4 - width / 2, COLUMNS)
        ax.axhline(0.5, color="grey", lw=0.8, ls=":")
        ax.set_title(f"{split} objects")
        ax.set_ylim(0, 1.05)
    axes[0].set_ylabel("accuracy")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    with _atomic_png(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def _atomic_png(path: Path):
    return atomic_path(path)
