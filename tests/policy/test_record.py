"""`narrated record`: rollouts written with Minari's DataCollector, read back with minari itself."""

from __future__ import annotations

import os

import numpy as np
import pytest

from narrated.errors import ConfigError
from narrated.policy.envs.tasks import TEST_SEED_START
from narrated.policy.record import Config, RecordError, record

minari = pytest.importorskip("minari", reason="minari is not installed (extra 'export')")


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    """A policy trained for 60 steps: what it learned does not matter, only that it acts."""
    from narrated.policy.train import Config as TrainConfig
    from narrated.policy.train import train

    root = tmp_path_factory.mktemp("policy")
    config = TrainConfig(timesteps=60, learning_starts=20, batch_size=16, buffer_size=200, output=root / "out",
                         runs_dir=root / "runs", progress=False, checkpoint_every=0, eval_every=0)
    return train(config).policy_dir


def _load(out, dataset_id, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    return minari.load_dataset(dataset_id)


def test_random_rollouts_open_in_minari(tmp_path, monkeypatch):
    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    summary = record(Config(out=tmp_path / "rollouts", episodes=3, random=True, seed=5))
    assert "MINARI_DATASETS_PATH" not in os.environ  # restored
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rollouts"]  # nothing beside --out
    dataset = _load(tmp_path / "rollouts", summary["dataset_id"], monkeypatch)
    assert dataset.total_episodes == 3 and dataset.total_steps == summary["steps"] == 15
    episodes = list(dataset.iterate_episodes())
    assert [int(e.id) for e in episodes] == [0, 1, 2]
    first = episodes[0]
    assert first.observations.shape == (6, 20) and first.actions.shape == (5,)
    assert set(first.infos["sentence"]) == {first.infos["sentence"][0]} and first.infos["sentence"][0].startswith("put")
    assert list(first.infos["episode_seed"]) == [TEST_SEED_START + 5] * 6
    env = dataset.recover_environment()
    assert env.spec.id == "narrated/PlaceObject-v0"
    observation, info = env.reset(seed=TEST_SEED_START + 5)
    np.testing.assert_array_equal(observation, first.observations[0])
    for action, expected in zip(first.actions, first.observations[1:], strict=True):
        observation, *_ = env.step(int(action))
        np.testing.assert_allclose(observation, expected, atol=1e-6)  # the rollout replays in the recovered env
    env.close()


def test_policy_rollouts_are_the_policys_actions(tiny_policy, tmp_path, monkeypatch):
    from narrated.policy.checkpoint import load_policy

    summary = record(Config(out=tmp_path / "rollouts", episodes=2, policy=tiny_policy))
    assert summary["env_id"] == "narrated/PlaceObject-v0" and summary["dataset_id"] == "narrated/placeobject-policy-v0"
    policy = load_policy(tiny_policy)
    successes = []
    for episode in _load(tmp_path / "rollouts", summary["dataset_id"], monkeypatch).iterate_episodes():
        assert [policy.act(o) for o in episode.observations[:-1]] == list(episode.actions)
        assert len(episode.infos["is_success"]) == len(episode.observations)
        assert not any(episode.infos["is_success"][:-1])  # known only once the subject is released
        successes.append(bool(episode.infos["is_success"][-1]))
    assert np.mean(successes) == summary["success_rate"]


def test_record_errors_are_one_line(tiny_policy, tmp_path):
    with pytest.raises(ConfigError, match="either --policy PATH or --random"):
        record(Config(out=tmp_path / "a"))
    with pytest.raises(ConfigError, match="not a registered env"):
        record(Config(out=tmp_path / "b", random=True, env_id="narrated/Nope-v0", episodes=1))
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "keep.txt").write_text("mine")
    with pytest.raises(RecordError, match="already holds files"):
        record(Config(out=tmp_path / "c", random=True, episodes=1))
    with pytest.raises(RecordError, match="takes object observations, not --obs rgb"):
        record(Config(out=tmp_path / "d", policy=tiny_policy, obs="rgb", episodes=1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"] and (tmp_path / "c" / "keep.txt").exists()


def test_rgb_rollouts_of_another_env_id(tmp_path, monkeypatch):
    summary = record(Config(out=tmp_path / "rgb", episodes=1, random=True, obs="rgb",
                            env_id="narrated/PlaceRelation-v0"))
    dataset = _load(tmp_path / "rgb", summary["dataset_id"], monkeypatch)
    episode = next(iter(dataset.iterate_episodes()))
    assert episode.observations["rgb"].shape == (6, 72, 72, 3) and episode.observations["rgb"].dtype == np.uint8
    env = dataset.recover_environment()
    assert env.spec.id == "narrated/PlaceRelation-v0" and env.spec.kwargs["obs_mode"] == "rgb"
    observation, _ = env.reset(seed=TEST_SEED_START)
    np.testing.assert_array_equal(observation["rgb"], episode.observations["rgb"][0])  # stored losslessly
    env.close()
