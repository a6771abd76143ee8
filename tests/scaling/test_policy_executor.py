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

    with pytest.raises(ConfigError, match="--executor 'k8s' is not one of local, ray"):
        run(Config(output=tmp_path, executor="k8s"))
