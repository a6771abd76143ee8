"""What each stage of `narrated reproduce` hands on: typed results, stored as JSON in ``stage.json``.

Paths are strings (absolute, or under the output folder, which `narrated.report.stages` stores relative
to it); tables are plain header + rows so that a cached stage reads back exactly what a fresh one gave.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from narrated.report.html import Table


@dataclass(frozen=True)
class DataResult:
    """The ``data`` stage: the generated datasets and what the teacher did in them."""

    datasets: list[str]
    videos: int
    demonstrations: int
    success: int
    example_video: str
    example_narration: list[str]


@dataclass(frozen=True)
class RewardsResult:
    """The ``rewards`` stage: Table 1 (long-format rows), the bias sweep and the first seed's checkpoints."""

    rows: list[dict]
    sweep: list[dict]
    table_csv: str
    table_png: str
    pretrained: str
    hardneg: str


@dataclass(frozen=True)
class FiguresResult:
    """The ``figures`` stage: the drawn figures."""

    figures: list[str]


@dataclass(frozen=True)
class SectionResult:
    """A policy stage: its tables, notes, figures ([path, caption]) and rollout videos ([path, caption])."""

    tables: list[Table]
    notes: list[str] = field(default_factory=list)
    images: list[list[str]] = field(default_factory=list)
    videos: list[list[str]] = field(default_factory=list)

    def __post_init__(self) -> None:  # read back from JSON, the tables are dicts
        object.__setattr__(self, "tables", [t if isinstance(t, Table) else Table(**t)
                                            for t in self.tables])


@dataclass(frozen=True)
class ReportResult:
    """The ``report`` stage: the page."""

    index: str
