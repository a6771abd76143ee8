"""The config of `narrated plot` (`narrated.reward.plot`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.errors import check_fields, validate_on_init


@dataclass(frozen=True)
class Config:
    """Draw the paper's reward-detector figures."""

    pretrained: str | Path = Path("checkpoints/pretrained")
    """Checkpoint trained on static images only (a folder or a store URL)."""
    finetuned: str | Path | None = None
    """Fine-tuned checkpoint (a folder or a store URL; default: the one shipped in the package)."""
    out: Path = Path("results/rewards")
    """Folder for retrieval.png, attention.png and score_over_time.png."""
    cache: Path = Path("data/cache")
    """Where the test video is generated and kept."""
    data: str | Path | None = None
    """Draw score_over_time.png on the first video of this dataset (a folder or a store URL) instead (e.g. one
    written by `narrated ingest --detector`)."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
