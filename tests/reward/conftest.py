"""Tiny fixtures for reward tests: a static set, a one-video demonstration dataset, a trained checkpoint."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def static_set():
    from narrated.reward.static import BiasModel, build_static_set

    return build_static_set(60, seed=3, bias=BiasModel.from_strength(0.5))


@pytest.fixture(scope="session")
def nvd_dataset(tmp_path_factory) -> Path:
    from narrated.demos.generate import Config, generate_dataset

    out = tmp_path_factory.mktemp("nvd") / "data"
    generate_dataset(Config(out=out, videos=1, seed=7, min_demos=6, max_demos=6), progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory, static_set) -> Path:
    from narrated.reward.pretrain import Config, pretrain

    out = tmp_path_factory.mktemp("ckpt") / "pretrained"
    pretrain(Config(out=out, train=replace(Config.train, epochs=2), runs=None, progress=False), static=static_set)
    static_set.save(out / "static.npz")
    return out
