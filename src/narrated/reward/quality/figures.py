"""Figures of the reward-quality benchmark: the relation confusion matrix of each split, and the progress
curves (decision margin, progress head, true progress) of a few held-out demonstrations."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt  # without a display matplotlib picks its Agg backend itself

from narrated.atomic import atomic_path
from narrated.goals import RELATIONS
from narrated.reward.quality.alignment import track_signals
from narrated.reward.quality.counterfactual import counterfactuals
from narrated.reward.quality.demos import DemoTrack


def _save(figure, path: Path) -> None:
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)


def draw_confusion(detector, tracks_by_split: dict[str, list[DemoTrack]], path: Path, seed: int = 0) -> None:
    """One 6 x 6 confusion matrix per split (rows: true relation, columns: the highest-margin sentence)."""
    figure, axes = plt.subplots(1, len(tracks_by_split), figsize=(4.6 * len(tracks_by_split), 4.2), squeeze=False)
    for axis, (split, tracks) in zip(axes[0], tracks_by_split.items(), strict=True):
        found = counterfactuals(detector, tracks, "margin", seed)
        axis.imshow(found.confusion, vmin=0, vmax=1, cmap="Blues")
        for row in range(len(RELATIONS)):
            for column in range(len(RELATIONS)):
                value = found.confusion[row, column]
                if value == value:  # not NaN
                    axis.text(column, row, f"{value:.2f}", ha="center", va="center", fontsize=7,
                              color="white" if value > 0.5 else "black")
        axis.set_xticks(range(len(RELATIONS)), RELATIONS, rotation=45, ha="right", fontsize=8)
        axis.set_yticks(range(len(RELATIONS)), [f"{r} ({n})" for r, n in zip(RELATIONS, found.confusion_counts,
                                                                               strict=True)], fontsize=8)
        axis.set_title(f"{split}: true relation (row) vs preferred sentence", fontsize=9)
    _save(figure, path)


def draw_progress_curves(detector, tracks: list[DemoTrack], path: Path, per_relation: int = 1) -> None:
    """Per-frame signals of the first `per_relation` held-out demonstrations of each relation."""
    chosen = []
    for relation in RELATIONS:
        chosen += [t for t in tracks if t.relation == relation][:per_relation]
    columns = 3
    rows = max(1, -(-len(chosen) // columns))
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 2.6 * rows), squeeze=False)
    for axis in axes.ravel()[len(chosen):]:
        axis.axis("off")
    for axis, track in zip(axes.ravel(), chosen, strict=False):
        signals = track_signals(detector, track)
        frames = track.frames - track.frames[0]
        axis.plot(frames, signals["true progress"], color="black", lw=2, label="true progress")
        if "progress" in signals:
            axis.plot(frames, signals["progress"], color="tab:green", label="progress head")
        margin = signals["margin"]
        span = max(1e-6, float(abs(margin).max()))
        axis.plot(frames, 0.5 + 0.5 * margin / span, color="tab:blue", ls="--", label="margin (scaled)")
        axis.set_ylim(-0.05, 1.05)
        axis.set_title(track.utterance[:60], fontsize=7)
        axis.set_xlabel("frame", fontsize=7)
    axes.ravel()[0].legend(fontsize=6, loc="upper left")
    _save(figure, path)


def draw_figures(detector, tracks_by_split: dict[str, list[DemoTrack]], out: Path, seed: int = 0) -> None:
    """``confusion.png`` and ``progress_curves.png`` (of the first split) into `out`."""
    out = Path(out)
    draw_confusion(detector, tracks_by_split, out / "confusion.png", seed)
    first = next(iter(tracks_by_split.values()))
    draw_progress_curves(detector, first, out / "progress_curves.png")
