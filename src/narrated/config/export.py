"""The config of `narrated export` (`narrated.demos.export`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal


@dataclass(frozen=True)
class Config:
    """Export a dataset of `narrated generate` or `narrated ingest` for other tools (LeRobot v3.0)."""

    data: Path
    """The narrated-demonstration dataset folder to export."""
    out: Path
    """The folder to write (must not exist yet, or be empty, unless --overwrite)."""
    format: Literal["lerobot"] = "lerobot"
    """The format: "lerobot" (LeRobot dataset, codebase version v3.0, as `LeRobotDataset` reads it)."""
    overwrite: bool = False
    """Replace --out if it already holds files (only once the new dataset is complete)."""
    keyframe_interval: int | None = None
    """None: copy the H.264 video streams as they are (decoded frames equal the source's). N: re-encode them
    with a keyframe every N frames (LeRobot's own encoder uses 2): faster random access in training, frames
    about one grey level off."""

    def validate(self) -> None:
        """Cross-field checks (the CLI calls this before work starts)."""
        from narrated.errors import apart, at_least

        if self.keyframe_interval is not None:
            at_least("keyframe_interval", self.keyframe_interval, 1)
        apart("out", self.out, "data", self.data)
