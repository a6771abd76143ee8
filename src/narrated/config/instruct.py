"""The config of `narrated instruct` (`narrated.policy.instruct`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from narrated.errors import NarratedError

#: The most tries more `narrated instruct --retries` gives one goal (each is a pick and a placement).
MAX_RETRIES = 5


class InstructionError(NarratedError, ValueError):
    """An instruction or policy this command cannot use (unknown object, unsupported relation, bad checkpoint)."""


@dataclass(frozen=True)
class Config:
    """Instruct a trained pick-and-place policy with a sentence."""

    sentence: tyro.conf.Positional[str]
    """The instruction: one goal ("put the lego inside the blue bowl") or several, carried out in order ("put the
    duck in the red box, then put it to the left of the blue bowl and the can on the book")."""
    policy: str | Path | None = None
    """A policy folder written by `narrated train-policy` (or its store URL); None: the six-relation policy shipped
    in the package."""
    video: Path | None = None
    """Write one mp4 of the whole chain here (every try's pick, moves and fall, each step's verdicts)."""
    seed: int = 0
    """Layout seed (where each object stands, the distractors); test-range seeds."""
    detector: bool = True
    """Ask the reward detector whether each goal was achieved (and every earlier one still holds): the closed
    loop. Without it nothing is retried and only the ground-truth rule's verdict is printed."""
    retries: int = 2
    """Tries more for a goal the reward detector says is not reached (0: open loop); at most `MAX_RETRIES`."""

    def __post_init__(self) -> None:
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or not 0 <= self.retries <= MAX_RETRIES:
            raise InstructionError(f"--retries {self.retries!r}: give a whole number from 0 to {MAX_RETRIES}")
        if self.video is not None and Path(self.video).suffix.lower() != ".mp4":
            raise InstructionError(f"--video {self.video}: videos are written as mp4; give a path ending in .mp4")
