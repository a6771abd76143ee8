"""`narrated benchmark policies --executor ray`: one Ray task per policy run, the same rows as the local pool."""

from __future__ import annotations

import csv

import pytest

from narrated.errors import ConfigError


def rows(folder) -> list[list[str]]:
    """table.csv's rows without the run's wall time and peak RSS (which differ from run to run)."""
    with (folder / "table.csv").open() as handle:
        return [row[:7] for row in csv.reader(handle)]


def test_ray_policy_benchmark_matches_local(local_ray, tmp_path):
    from narrated.policy.benchmark import Config, run

    tiny = {"obs": ("object",), "rewards": ("oracle",), "seeds": (0,), "timesteps": 60, "test_episodes": 2,
            "curve_every": 0, "workers": 1}
    run(Config(output=tmp_path / "local", **tiny))
    run(Config(output=tmp_path / "ray", executor="ray", **tiny))
    assert sorted(rows(tmp_path / "ray")) == sorted(rows(tmp_path / "local"))
    assert len(rows(tmp_path / "ray")) == 2  # the header and the run's row
    assert (tmp_path / "ray" / "policies").is_dir()  # the tasks wrote their policies where the driver said


def test_policy_benchmark_executor_is_checked(tmp_path):
    from narrated.policy.benchmark import Config, run

    with pytest.raises(ConfigError, match="--executor must be one of local, ray; got 'k8s'"):
        run(Config(output=tmp_path, executor="k8s"))


def test_gpus_per_run_is_ray_only_and_a_gpu_run_trains_on_cuda():
    from narrated.config.benchmark_policies import Config
    from narrated.config.train_policy import Config as TrainConfig
    from narrated.policy.table2b import device

    with pytest.raises(ConfigError, match="--gpus-per-run 1 asks Ray to give each run a GPU, but --executor is local"):
        Config(gpus_per_run=1)
    with pytest.raises(ConfigError, match="--gpus-per-run must be a number >= 0"):
        Config(executor="ray", gpus_per_run=-1)
    assert Config(executor="ray", gpus_per_run=0.5).gpus_per_run == 0.5
    assert (device(0.0), device(0.5), device(1)) == ("cpu", "cuda", "cuda")
    import torch

    if not torch.cuda.is_available():  # this machine: asking for CUDA is one clear line, not a crash in SB3
        with pytest.raises(ConfigError, match="--device cuda: torch sees no CUDA GPU"):
            TrainConfig(device="cuda")
    assert TrainConfig(device="auto").device == "auto"
