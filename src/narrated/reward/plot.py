"""`narrated plot`: draw the reward figures (retrieval, attention, score over time) for two checkpoints."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.errors import check_fields, validate_on_init


@dataclass(frozen=True)
class Config:
    """Draw the paper's reward-detector figures."""

    pretrained: Path = Path("checkpoints/pretrained")
    """Checkpoint trained on static images only."""
    finetuned: Path | None = None
    """Fine-tuned checkpoint (default: the one shipped in the package)."""
    out: Path = Path("results/rewards")
    """Folder for retrieval.png, attention.png and score_over_time.png."""
    cache: Path = Path("data/cache")
    """Where the test video is generated and kept."""
    data: Path | None = None
    """Draw score_over_time.png on the first video of this dataset instead (e.g. one written by
    `narrated ingest --detector`)."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)


def run(config: Config) -> None:
    """Draw the figures and print their paths."""
    from narrated.reward.detector import DEFAULT_CHECKPOINT
    from narrated.reward.figures import draw_all

    for path in draw_all(config.pretrained, config.finetuned or DEFAULT_CHECKPOINT, config.out, config.cache,
                         config.data):
        print(path)
