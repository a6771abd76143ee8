"""The config of `narrated generate` (`narrated.demos.generate`)."""

from __future__ import annotations

from dataclasses import dataclass

from narrated.config.choices import Split
from narrated.errors import ConfigError, check_fields, validate_on_init
from narrated.executors import ExecutorKind, check_executor


@dataclass(frozen=True)
class Config:
    """Simulate narrated demonstration videos into a dataset folder."""

    out: str = "data/nvd"
    """The dataset folder to write (created; a partly written one is resumed): a path, a ``file://`` URL or
    an fsspec store URL such as ``s3://bucket/nvd`` (see --storage-options)."""
    videos: int = 14
    """How many videos (each with 14-30 demonstrations); the paper fine-tunes on 14."""
    seed: int = 0
    """Seed of the first video; video k uses seed + k."""
    audio: bool = False
    """Speak the narration with espeak-ng into audio/<id>.wav and mux it into the mp4."""
    image_size: int = 128
    """Width and height of the rendered frames, in pixels."""
    workers: int = 1
    """Processes (or Ray tasks in flight), each with its own physics client."""
    executor: ExecutorKind = "local"
    """Where the videos are made: "local" (a process pool of --workers) or "ray" (one Ray task per video)."""
    ray_address: str | None = None
    """With --executor ray: "auto" (this machine's cluster), "ray://host:10001", or None for a local Ray."""
    storage_options: str | None = None
    """With a store URL as --out: the fsspec filesystem's options as JSON, e.g.
    '{"client_kwargs": {"endpoint_url": "http://127.0.0.1:9000"}}' (or set AWS_ENDPOINT_URL)."""
    split: Split = "seen"
    """Which assets to use: "seen" (training) or "unseen" (held out)."""
    fps: float = 10.0
    """Frames per second of the videos."""
    min_demos: int = 14
    """Fewest demonstrations per video."""
    max_demos: int = 30
    """Most demonstrations per video."""
    beside_distance: tuple[float, float] | None = None
    """(min, max) distance (m) from the reference of a subject placed behind / in front of / left of /
    right of it; None: the teacher's default, 5-14 cm (`narrated.sim.teacher.TeacherConfig`)."""
    beside_spread: float | None = None
    """Sideways offset of such placements, at most this fraction of their distance; None: the
    teacher's default, 0.35."""
    overwrite: bool = False
    """Delete the dataset in --out first if it was made with other settings (without it, such a re-run is
    refused, naming the settings that differ)."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        from narrated.storage import parse_options

        check_executor(self.executor, self.ray_address)
        parse_options(self.storage_options)
        if self.max_demos < self.min_demos:
            raise ConfigError(f"--max-demos ({self.max_demos}) is below --min-demos ({self.min_demos}); "
                              "make --max-demos at least --min-demos")
        if self.beside_distance is not None:
            low, high = self.beside_distance
            if not 0 < low <= high <= 1:
                raise ConfigError(f"--beside-distance must be (min, max) metres with 0 < min <= max <= 1, "
                                  f"got {self.beside_distance}")

    def teacher_overrides(self) -> dict:
        """The `narrated.sim.teacher.TeacherConfig` fields this config sets: fps, demos, split, and the
        placement settings given (None keeps the teacher's default)."""
        overrides = {"fps": self.fps, "demos": (self.min_demos, self.max_demos), "split": self.split}
        if self.beside_distance is not None:
            overrides["beside_distance"] = tuple(self.beside_distance)
        if self.beside_spread is not None:
            overrides["beside_spread"] = self.beside_spread
        return overrides
