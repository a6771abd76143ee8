"""DQN training, checkpoints and the instruct command, on tiny budgets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.place import TEST_SEED_START, PlaceObjectEnv
from narrated.policy.instruct import Config as InstructConfig
from narrated.policy.instruct import InstructionError, instruct, task_from_sentence
from narrated.policy.nets import PaperDQN, RandomShiftReplayBuffer, random_shift
from narrated.policy.train import Config, train


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    config = Config(timesteps=60, learning_starts=20, batch_size=16, buffer_size=200, output=root / "out",
                    runs_dir=root / "runs", progress=False, checkpoint_every=50, eval_every=0)
    return train(config), config


def test_train_policy_smoke(trained):
    result, config = trained
    assert (result.policy_dir / "model.safetensors").exists() and (result.policy_dir / "config.json").exists()
    assert (result.policy_dir / "resume" / "model.zip").exists()
    assert any(config.runs_dir.iterdir())


def test_save_load_gives_same_actions(trained):
    result, _ = trained
    a, b = load_policy(result.policy_dir), load_policy(result.policy_dir)
    env = PlaceObjectEnv()
    observations = [env.reset(seed=TEST_SEED_START + i)[0] for i in range(5)]
    env.close()
    assert [a.act(o) for o in observations] == [b.act(o) for o in observations]
    model = PaperDQN.load(result.policy_dir / "resume" / "model.zip")
    # the resumable SB3 model and the safetensors export were saved at different steps; both must act
    assert all(0 <= int(np.asarray(model.predict(o, deterministic=True)[0])) < 4 for o in observations)


def test_rgb_policy_trains_and_loads(tmp_path):
    config = Config(obs="rgb", timesteps=30, learning_starts=10, batch_size=8, buffer_size=100,
                    output=tmp_path / "out", runs_dir=tmp_path / "runs", progress=False, checkpoint_every=0)
    result = train(config)
    policy = load_policy(result.policy_dir)
    env = PlaceObjectEnv(obs_mode="rgb")
    observation, _ = env.reset(seed=TEST_SEED_START)
    assert 0 <= policy.act(observation) < 4
    env.close()
    meta_path = result.policy_dir / "config.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "format_version": 3}))  # before the RGB camera changed
    with pytest.raises(ValueError, match="retrain"):
        load_policy(result.policy_dir)


def test_format_3_object_policies_still_load(trained, tmp_path):
    import shutil

    result, _ = trained
    copy = shutil.copytree(result.policy_dir, tmp_path / "old", ignore=shutil.ignore_patterns("resume"))
    meta = json.loads((copy / "config.json").read_text())
    for key in ("task", "goal_encoding", "goal_features"):  # format 3 and 4 files have none of these
        meta.pop(key)
    (copy / "config.json").write_text(json.dumps({**meta, "format_version": 3}))
    old = load_policy(copy)
    assert old.obs_mode == "object" and old.task == "in" and old.env_kwargs() == {}
    (copy / "config.json").write_text(json.dumps({**meta, "format_version": 2}))
    with pytest.raises(ValueError, match="formats 3-"):
        load_policy(copy)


def test_rgb_policy_with_shift_augmentation_trains(tmp_path):
    config = Config(obs="rgb", timesteps=30, learning_starts=10, batch_size=8, buffer_size=100, augment_shift=3,
                    output=tmp_path / "out", runs_dir=tmp_path / "runs", progress=False, checkpoint_every=0)
    assert load_policy(train(config).policy_dir).obs_mode == "rgb"
    with pytest.raises(ValueError, match="obs='rgb'"):
        train(Config(obs="object", augment_shift=3, output=tmp_path / "o", runs_dir=tmp_path / "runs"))


def test_random_shift_moves_each_image_by_its_own_offset():
    import torch

    images = torch.randint(0, 256, (16, 3, 12, 12), dtype=torch.uint8)
    shifted = random_shift(images, 2, np.random.default_rng(0))
    assert shifted.shape == images.shape and shifted.dtype == torch.uint8
    assert random_shift(images, 0) is images
    offsets = set()
    for image, out in zip(images, shifted, strict=True):
        padded = torch.nn.functional.pad(image[None].float(), (2, 2, 2, 2), mode="replicate")[0]
        found = [(dy, dx) for dy in range(5) for dx in range(5)
                 if torch.equal(padded[:, dy : dy + 12, dx : dx + 12].to(torch.uint8), out)]
        assert found, "every output is a crop of the replicate-padded input"
        offsets.add(found[0])
    assert len(offsets) > 1


def test_shift_buffer_shifts_samples_only():
    import gymnasium as gym

    space = gym.spaces.Dict({"rgb": gym.spaces.Box(0, 255, (3, 8, 8), np.uint8),
                             "step": gym.spaces.Box(0.0, 1.0, (2,), np.float32)})
    buffer = RandomShiftReplayBuffer(10, space, gym.spaces.Discrete(4), device="cpu", pad=2)
    rng = np.random.default_rng(1)
    stored = []
    for _ in range(10):
        obs = {"rgb": rng.integers(0, 256, (1, 3, 8, 8), dtype=np.uint8), "step": np.zeros((1, 2), np.float32)}
        stored.append(obs["rgb"][0].copy())
        buffer.add(obs, obs, np.array([0]), np.array([0.0]), np.array([False]), [{}])
    np.random.seed(0)
    samples = buffer.sample(32)
    assert samples.observations["rgb"].shape == (32, 3, 8, 8)
    assert not all(any(np.array_equal(s, image) for s in stored) for image in samples.observations["rgb"].numpy())
    assert all(any(np.array_equal(s, image) for s in stored) for image in buffer.observations["rgb"][:, 0])


def test_staircase_exploration():
    model = PaperDQN("MlpPolicy", "CartPole-v1", learning_starts=10, buffer_size=100)
    assert [model.staircase_rate(n) for n in (0, 999, 1000, 7999, 8000, 20000)] == pytest.approx(
        [0.8, 0.8, 0.7, 0.1, 0.0, 0.0]
    )


def test_same_seed_same_training(tmp_path):
    def weights(name):
        config = Config(timesteps=40, learning_starts=10, batch_size=8, buffer_size=100, output=tmp_path / name,
                        runs_dir=tmp_path / "runs", progress=False, checkpoint_every=0)
        policy = load_policy(train(config).policy_dir)
        return [p.detach().numpy().copy() for p in policy.q_net.parameters()]

    for a, b in zip(weights("a"), weights("b"), strict=True):
        np.testing.assert_array_equal(a, b)


def test_instruct_smoke(trained, tmp_path, stand_in_scorer):
    result, _ = trained
    video = tmp_path / "rollout.mp4"
    outcome = instruct(InstructConfig("put the teddy inside the green basket", policy=result.policy_dir,
                                      video=video), scorer=stand_in_scorer)
    assert isinstance(outcome["success"], bool) and isinstance(outcome["detector"], bool)
    assert len(outcome["actions"]) == 5 and video.stat().st_size > 0
    again = instruct(InstructConfig("put the teddy inside the green basket", policy=result.policy_dir),
                     scorer=stand_in_scorer)
    assert again == outcome  # the same episode and actions, recorded or not


@pytest.mark.parametrize(
    ("sentence", "message"),
    [
        ("put the zebra inside the red box", "no object called 'zebra'.*subjects for 'in': ball, board, book, can"),
        ("put the cube under the red box", "supported relations are in, on, behind"),
        ("put the cube on the red box", "cannot use 'box' as the reference of 'on'; references for 'on': board, book"),
        ("put the cube inside the duck", "references for 'in': basket, bowl, box"),
        ("put the blue box left of the book", "cannot use 'box' as the subject"),
        ("put the book inside the red box", "the book does not fit in the box .*; the book can go inside: tray"),
        ("put the duck on the cube", "the duck does not stay on the cube .*; the duck can go on top of: book, board"),
        ("put the cube left of the red cube", "both a cube"),
    ],
)
def test_instruct_clear_errors(sentence, message):
    with pytest.raises(InstructionError, match=message):
        task_from_sentence(sentence)


@pytest.mark.parametrize(
    ("sentence", "task"),
    [
        ("put the jenga block to the right of the book", ("jenga", "right of", "book")),
        ("the orange goes onto the book", ("orange", "on", "book")),
        ("put the domino on the book", ("domino", "on", "book")),
        ("put the book to the left of the bowl", ("book", "left of", "bowl")),
        ("put the jenga inside the tray", ("jenga", "in", "tray")),
    ],
)
def test_instruct_takes_every_triple_physics_allows(sentence, task):
    parsed = task_from_sentence(sentence)
    assert (parsed.subject, parsed.relation, parsed.reference) == task


def test_an_in_policy_refuses_other_relations(trained):
    result, _ = trained
    with pytest.raises(InstructionError, match="this policy carries out 'in'.*default six-relation policy"):
        instruct(InstructConfig("put the duck to the left of the book", policy=result.policy_dir, detector=False))


@pytest.mark.parametrize("make_bad", ["missing", "reward_checkpoint", "future_format"])
def test_bad_policy_folders_are_one_line_errors(tmp_path, trained, make_bad):
    import shutil

    folder = tmp_path / "policy"
    if make_bad == "reward_checkpoint":
        folder.mkdir()
        (folder / "config.json").write_text(json.dumps({"format_version": 3, "model": {}}))
    elif make_bad == "future_format":
        shutil.copytree(trained[0].policy_dir, folder, ignore=shutil.ignore_patterns("resume"))
        meta = json.loads((folder / "config.json").read_text())
        (folder / "config.json").write_text(json.dumps({**meta, "format_version": 99}))
    with pytest.raises(InstructionError) as caught:
        instruct(InstructConfig("put the duck inside the red box", policy=folder, detector=False))
    assert "\n" not in str(caught.value) and ("policy" in str(caught.value))


def test_benchmark_writes_a_row_per_run(tmp_path):
    from narrated.policy.benchmark import Config, run

    run(Config(obs=("object",), rewards=("oracle",), seeds=(0,), timesteps=60, test_episodes=2, curve_every=0,
               output=tmp_path))
    rows = (tmp_path / "table.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("ObjectPolicyNet,R_gt,True,0,60,")
    assert "ObjectPolicyNet(R_gt)" in (tmp_path / "table.md").read_text()


@pytest.mark.parametrize(("overrides", "message"), [
    ({"task": "relations", "relation_weights": (1.0, 1.0)}, "6 finite non-negative numbers"),
    ({"task": "relations", "relation_weights": (0.0,) * 6}, "not all 0"),
    ({"relation_weights": (1.0,) * 6}, "--task relations only"),
    ({"goal_encoding": "embedding"}, "--task relations only"),
])
def test_relation_options_are_checked_before_training(overrides, message):
    from narrated.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        Config(**overrides)


def test_instruct_video_must_be_mp4():
    with pytest.raises(InstructionError, match="ending in .mp4"):
        InstructConfig("put the duck inside the red box", video="rollout.avi")
