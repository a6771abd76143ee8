"""The config of `narrated benchmark rewards` (`narrated.reward.benchmark`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.errors import ConfigError, check_fields, flag, validate_on_init
from narrated.executors import ExecutorKind, check_executor


@dataclass(frozen=True)
class Config:
    """Measure reward-detector accuracy as in the paper's Table 1."""

    out: Path = Path("results/rewards")
    """Folder for table.csv, bias_sweep.csv, table1.png, figures and per-seed checkpoints."""
    cache: Path = Path("data/cache")
    """Folder where generated demonstration datasets and rendered image sets are kept between runs."""
    seeds: int = 3
    """Independent repetitions (static set, videos, initialisation and benchmark images all change)."""
    videos: int = 14
    """Demonstration videos to fine-tune on (the paper: 14)."""
    images: int = 2000
    """Static pretraining images."""
    bias: float = 0.8
    """Strength of the static set's biases for the main table."""
    sweep: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    """Bias strengths for the pretrained-accuracy sweep (empty: no sweep)."""
    sweep_seeds: int = 1
    """Seeds of the bias sweep."""
    per_relation: int = 100
    """Benchmark images per relation (half positive)."""
    pretrain_epochs: int = 30
    """Pretraining epochs."""
    finetune_epochs: int = 15
    """Fine-tuning epochs."""
    figures: bool = True
    """Also draw the retrieval, attention and score-over-time figures (seed 0)."""
    progress: bool = True
    """Show progress bars."""
    workers: int = 1
    """Seeds run at once (processes, or Ray tasks in flight); 1 runs them here, one after another."""
    executor: ExecutorKind = "local"
    """Where the seeds run: "local" (processes) or "ray" (one Ray task per seed; --out and --cache must then
    be on storage every node sees, e.g. a shared file system)."""
    ray_address: str | None = None
    """With --executor ray: "auto", "ray://host:10001", or None for a local Ray."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        from narrated.seeds import MAX_BENCHMARK_SEEDS, MAX_BENCHMARK_VIDEOS

        check_executor(self.executor, self.ray_address)
        for name, value, limit, why in (
                ("videos", self.videos, MAX_BENCHMARK_VIDEOS, "two seeds' training datasets would share videos"),
                ("seeds", self.seeds, MAX_BENCHMARK_SEEDS, "benchmark images would repeat the figures'"),
                ("sweep_seeds", self.sweep_seeds, MAX_BENCHMARK_SEEDS, "benchmark images would repeat the figures'")):
            if value > limit:
                raise ConfigError(f"{flag(name)} must be at most {limit} here ({why}, narrated.seeds); got {value}")
