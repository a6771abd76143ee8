"""The config of `narrated reproduce` (`narrated.report.reproduce`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from narrated.errors import check_fields, validate_on_init
from narrated.executors import ExecutorKind, check_executor

#: A stage of the pipeline, in the order they run.
StageName = Literal["data", "rewards", "figures", "quality", "policies", "relations", "report"]
STAGES: tuple[str, ...] = get_args(StageName)


@dataclass(frozen=True)
class Config:
    """Reproduce the paper end to end and write an HTML report."""

    out: Path = Path("outputs/reproduce")
    """Folder for the stages' outputs (OUT/stages/...), shared caches (OUT/cache) and the report (OUT/report)."""
    budget: Literal["quick", "full"] = "quick"
    """quick: small budgets (about 15 minutes on 2 cores; the report states them); full: the paper's (3 seeds,
    full training). --quick and --full are short for --budget quick / --budget full."""
    force: tuple[StageName, ...] = ()
    """Stages to redo even if cached: data, rewards, figures, quality, policies, relations, report."""
    seed: int = 0
    """Base seed of every stage."""
    executor: ExecutorKind = "local"
    """Where the policy stages' runs train: local processes or one Ray task per run (same numbers)."""
    ray_address: str | None = None
    """With --executor ray: "auto", "ray://host:10001", or None for a local Ray."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        check_executor(self.executor, self.ray_address)
