"""Shared fixtures: tiny datasets and scenes built in seconds (factory fixtures, as in LeRobot)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Under pytest-xdist (the README's `pytest -n 2`) each worker is one process of N on N cores: one torch / OpenMP
# thread each (set before torch is first imported; the commands they start inherit it), so the workers do not
# fight over the cores. Tests never assert a number that depends on the thread count.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_variable, "1")


@pytest.fixture(scope="session")
def tiny_dataset_factory(tmp_path_factory):
    """Build (once per set of arguments) a tiny generated NVD dataset and return its folder."""
    from narrated.demos.generate import Config, generate_dataset

    made: dict[tuple, Path] = {}

    def make(videos: int = 2, seed: int = 0, demos: int = 3, image_size: int = 64, audio: bool = False) -> Path:
        key = (videos, seed, demos, image_size, audio)
        if key not in made:
            out = tmp_path_factory.mktemp("nvd")
            config = Config(out=out, videos=videos, seed=seed, min_demos=demos, max_demos=demos,
                            image_size=image_size, audio=audio)
            generate_dataset(config, progress=False)
            made[key] = out
        return made[key]

    return make


@pytest.fixture
def scene():
    """A robot-less tabletop scene (fast), closed after the test."""
    from narrated.sim import TabletopScene

    with TabletopScene(image_size=(64, 64), with_robot=False) as world:
        yield world
