"""`narrated plot`: draw the reward figures (retrieval, attention, score over time) for two checkpoints."""

from __future__ import annotations

from narrated.config.plot import Config
from narrated.reward.detector import DEFAULT_CHECKPOINT
from narrated.reward.figures import draw_all
from narrated.staging import fetch


def run(config: Config) -> None:
    """Draw the figures and print their paths."""
    for path in draw_all(fetch(config.pretrained, what="--pretrained"),
                         fetch(config.finetuned, what="--finetuned") or DEFAULT_CHECKPOINT, config.out, config.cache,
                         fetch(config.data)):
        print(path)
