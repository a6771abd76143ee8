"""The PlaceObject env: Gymnasium compliance, oracle ceiling, determinism, seed ranges, rewards."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import narrated.policy.envs  # noqa: F401
from narrated.policy.envs import PLACE_OBJECT_ID
from narrated.policy.envs.place import (
    EPISODE_STEPS,
    HOLD_HEIGHT,
    OBS_IMAGE_SIZE,
    REGION_SIZE,
    TEST_SEED_START,
    PlaceObjectEnv,
    area_average,
    box_features,
    container_footprint_centre,
    observation_camera,
    sample_episode,
    workspace_camera,
)
from narrated.policy.oracle import plan


@pytest.mark.parametrize("obs_mode", ["object", "rgb"])
def test_check_env(obs_mode):
    env = gym.make(PLACE_OBJECT_ID, obs_mode=obs_mode)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("make_camera", [workspace_camera, observation_camera])
def test_cameras_see_region_at_both_heights(make_camera):
    camera = make_camera(72, 72)
    half = np.asarray(REGION_SIZE) / 2
    corners = [(sx * half[0], sy * half[1], z) for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, HOLD_HEIGHT)]
    pixels = camera.world_to_pixel(np.array(corners))
    assert (pixels >= 0).all() and (pixels < 72).all()


def test_observation_camera_has_more_pixels_per_cm():
    def pixels_per_cm(camera):
        points = camera.world_to_pixel(np.array([[0, 0, 0], [0, 0.01, 0], [0.01, 0, 0]]))
        return np.linalg.norm(points[1:] - points[0], axis=1)

    assert (pixels_per_cm(observation_camera(72, 72)) > pixels_per_cm(workspace_camera(72, 72))).all()


def test_rgb_observation_is_the_area_average_of_a_twice_larger_render():
    env = PlaceObjectEnv(obs_mode="rgb")
    observation, _ = env.reset(seed=TEST_SEED_START)
    big = env.scene.render(segmentation=False, camera=observation_camera(144, 144)).rgb
    expected = big.astype(float).reshape(72, 2, 72, 2, 3).mean(axis=(1, 3))
    assert observation["rgb"].shape == (OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3)
    assert np.abs(observation["rgb"].astype(float) - expected).max() <= 0.5
    assert area_average(big, 1) is big
    env.close()


@pytest.mark.parametrize("split", ["seen", "unseen"])
def test_oracle_rollout_succeeds(split):
    env = PlaceObjectEnv(split=split)
    for seed in range(TEST_SEED_START, TEST_SEED_START + 3):
        env.reset(seed=seed)
        actions, planned, _ = plan(env)
        assert planned
        for action in actions:
            _, reward, terminated, _, info = env.step(action)
        assert terminated and info["is_success"] and reward > 0.5
    env.close()


def test_same_seed_same_episode_and_rewards():
    def rollout():
        env = PlaceObjectEnv()
        observation, _ = env.reset(seed=123)
        rewards = [env.step(a)[1] for a in (0, 2, 3, 1, 2)]
        env.close()
        return observation, rewards

    (obs_a, rewards_a), (obs_b, rewards_b) = rollout(), rollout()
    np.testing.assert_array_equal(obs_a, obs_b)
    assert rewards_a == rewards_b


def test_training_episodes_use_seeds_below_the_test_range():
    env = PlaceObjectEnv()
    env.reset(seed=5)
    seeds = [env.reset()[1]["episode_seed"] for _ in range(20)]
    assert all(0 <= s < TEST_SEED_START for s in seeds)
    env.close()


def test_splits_use_disjoint_assets():
    seen = {sample_episode(s, "seen").task for s in range(200)}
    unseen = {sample_episode(s, "unseen").task for s in range(200)}
    assert not {t.subject for t in seen} & {t.subject for t in unseen}
    assert not {t.container for t in seen} & {t.container for t in unseen}


def test_binary_only_rewards_are_zero_before_the_drop():
    env = PlaceObjectEnv(shaped=False)
    env.reset(seed=TEST_SEED_START)
    rewards = [env.step(0)[1] for _ in range(EPISODE_STEPS)]
    assert rewards[:-1] == [0.0] * (EPISODE_STEPS - 1) and rewards[-1] in (0.0, 1.0)
    env.close()


def test_learned_reward_with_stand_in_scorer(stand_in_scorer):
    env = PlaceObjectEnv(reward="learned", scorer=stand_in_scorer, synthesis_samples=16)
    _, info = env.reset(seed=TEST_SEED_START)
    goal = info["goal_position"]
    assert np.linalg.norm(goal[:2] - np.asarray(env.episode.container_xy)) < 0.03  # the scorer prefers "inside"
    actions, _, _ = plan(env)
    for action in actions:
        *_, info = env.step(action)
    assert info["is_success"] and isinstance(info["reward_success"], bool)
    env.close()


def test_unknown_reward_is_a_clear_error():
    with pytest.raises(ValueError, match="reward must be"):
        PlaceObjectEnv(reward="magic")


def test_projected_boxes_match_the_segmentation_boxes():
    # the default object observation projects 3D bounding boxes; the container's box agrees with the
    # rendered segmentation box to about a pixel of the 128-pixel image, and both see the same step
    projected, rendered = PlaceObjectEnv(box_source="projected"), PlaceObjectEnv(box_source="render")
    for seed in (TEST_SEED_START, TEST_SEED_START + 1):
        a, _ = projected.reset(seed=seed)
        b, _ = rendered.reset(seed=seed)
        assert np.abs(a[5:9] - b[5:9]).max() * 128 < 2.0  # container centre and size, pixels
        assert np.abs(a[0:2] - b[0:2]).max() * 128 < 2.0  # subject centre
        np.testing.assert_array_equal(a[-(EPISODE_STEPS + 1):], b[-(EPISODE_STEPS + 1):])
    projected.close()
    rendered.close()


def test_offset_feature_points_from_subject_to_container():
    env = PlaceObjectEnv()
    observation, _ = env.reset(seed=TEST_SEED_START)
    offset = np.asarray(env.episode.container_xy) - env.scene.centre(env.subject)[:2]
    np.testing.assert_allclose(observation[10:12] * 0.4, offset, atol=0.01)  # coarse offset, metres
    actions, _, _ = plan(env)
    for action in actions[:-1]:
        observation, *_ = env.step(action)
    # the oracle brings the subject over the container: the fine offset is within a couple of cm
    assert np.abs(observation[12:14] * 0.05).max() < 0.02
    env.close()


@pytest.mark.parametrize("split", ["seen", "unseen"])
def test_container_footprint_centre_needs_no_height(split):
    # box (3.5 cm), bowl (2.5 cm) and the taller unseen basket (5 cm): within ~1.5 cm and unbiased, each
    env = PlaceObjectEnv(split=split)
    errors: dict[str, list] = {}
    for index in range(30):
        env.reset(seed=TEST_SEED_START + index)
        features = box_features(env.projected_box(env.container), (env._box_camera.width, env._box_camera.height))
        estimate = container_footprint_centre(features, env._box_camera)
        errors.setdefault(env.episode.task.container, []).append(estimate - np.asarray(env.episode.container_xy))
    env.close()
    for container, error in errors.items():
        error = np.asarray(error)
        assert np.linalg.norm(error, axis=1).max() < 0.015, container
        assert np.abs(error.mean(axis=0)).max() < 0.004, container


def test_box_source_is_checked():
    with pytest.raises(ValueError, match="box_source"):
        PlaceObjectEnv(box_source="lidar")
