"""The six-relation task family: PlaceRelation-v0's compliance, layouts, rewards, oracle, policies and instruct."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import narrated.policy.envs  # noqa: F401
from narrated.goals import RELATIONS
from narrated.policy.envs import PLACE_RELATION_ID
from narrated.policy.envs.place import TEST_SEED_START, PlaceObjectEnv
from narrated.policy.envs.tasks import RELATION_ASSETS, reachable, sample_relation_episode
from narrated.policy.observations import ObjectLayout, relation_one_hot
from narrated.policy.oracle import plan
from narrated.policy.rewards import oracle_goal


@pytest.mark.parametrize("obs_mode", ["object", "rgb"])
def test_check_env(obs_mode):
    env = gym.make(PLACE_RELATION_ID, obs_mode=obs_mode)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_episodes_cover_every_relation_with_its_own_assets():
    for split in ("seen", "unseen"):
        episodes = [sample_relation_episode(seed, split) for seed in range(300)]
        assert {e.task.relation for e in episodes} == set(RELATIONS)
        for episode in episodes:
            references, subjects = RELATION_ASSETS[episode.task.relation][split]
            assert episode.task.reference in references and episode.task.subject in subjects
            assert episode.task.subject != episode.task.reference
    seen = {e.task.subject for e in (sample_relation_episode(s, "seen") for s in range(300))}
    unseen = {e.task.subject for e in (sample_relation_episode(s, "unseen") for s in range(300))}
    assert not seen & unseen


def test_layouts_are_a_function_of_the_seed_and_reachable():
    a = [sample_relation_episode(TEST_SEED_START + i, "seen") for i in range(40)]
    b = [sample_relation_episode(TEST_SEED_START + i, "seen") for i in range(40)]
    assert a == b
    for episode in a:
        if episode.task.relation not in ("in", "on"):
            assert reachable(episode.task, episode.reference_xy)


def test_relation_weights_shift_the_mix():
    episodes = [sample_relation_episode(s, "seen", weights=(5, 1, 1, 1, 1, 1)) for s in range(600)]
    share = np.mean([e.task.relation == "in" for e in episodes])
    assert 0.4 < share < 0.6  # 5 / 10 expected


def test_observation_tells_the_relation():
    env = PlaceObjectEnv(relations=RELATIONS)
    layout = ObjectLayout(len(RELATIONS))
    for index in range(12):
        observation, info = env.reset(seed=TEST_SEED_START + index)
        assert observation.shape == (layout.size,)
        np.testing.assert_array_equal(observation[layout.goal], relation_one_hot(info["relation"]))
    env.close()


@pytest.mark.parametrize("relation", RELATIONS)
def test_oracle_reaches_every_relation_and_the_goal_point_satisfies_it(relation):
    env = PlaceObjectEnv(relations=(relation,), split="unseen" if relation == "on" else "seen")
    for index in range(3):
        env.reset(seed=TEST_SEED_START + index)
        actions, success, _ = plan(env)
        assert success
        for action in actions:
            _, reward, terminated, _, info = env.step(action)
        assert terminated and info["is_success"] and info["reward_success"]
        assert reward > 0.5  # the binary reward arrives at the end
    # the R_gt goal point itself satisfies the relation: put the subject there and ask the rule
    env.reset(seed=TEST_SEED_START + 7)
    goal = oracle_goal(env.scene, env.episode, env.subject, env.reference)
    env.scene.release()
    env.scene.place(env.subject, tuple(goal), 0.0)
    assert relation in env.scene.relations(env.subject, env.reference)
    env.close()


def test_shaping_pulls_towards_the_goal_for_directional_relations():
    env = PlaceObjectEnv(relations=("left of",))
    env.reset(seed=TEST_SEED_START)
    actions, _, _ = plan(env)
    _, reward, *_ = env.step(actions[0])
    assert reward > 0  # the oracle's first move brings the subject nearer the goal point
    env.close()


def test_try_sequence_leaves_the_episode_as_it_was():
    # a what-if rollout changes nothing: the real steps after it end exactly as in an env that never tried
    tried, fresh = PlaceObjectEnv(relations=RELATIONS), PlaceObjectEnv(relations=RELATIONS)
    for env in (tried, fresh):
        env.reset(seed=TEST_SEED_START + 3)
        env.reset(seed=TEST_SEED_START + 3)  # a second reset: the first episode of a fresh env differs by ~1e-7
    outcome = tried.try_sequence([0, 2, 1, 3, 0])
    for action in [0, 2, 1, 3, 0]:
        a, *_, info_a = tried.step(action)
        b, *_, info_b = fresh.step(action)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(tried.scene.centre(tried.subject), fresh.scene.centre(fresh.subject))
    assert info_a["is_success"] == info_b["is_success"] == outcome
    tried.close()
    fresh.close()


def test_learned_reward_synthesizes_a_goal_for_every_relation(stand_in_scorer):
    env = PlaceObjectEnv(relations=RELATIONS, reward="learned", scorer=stand_in_scorer, synthesis_samples=16)
    for index in range(6):
        _, info = env.reset(seed=TEST_SEED_START + index)
        assert np.isfinite(info["goal_position"]).all()
    env.close()


def test_relation_policy_trains_saves_and_loads(tmp_path):
    from narrated.policy.checkpoint import load_policy
    from narrated.policy.train import Config, train

    config = Config(task="relations", timesteps=60, learning_starts=20, batch_size=16, buffer_size=200,
                    output=tmp_path / "out", runs_dir=tmp_path / "runs", progress=False, checkpoint_every=0)
    result = train(config)
    policy = load_policy(result.policy_dir)
    assert policy.task == "relations" and policy.relations == RELATIONS
    env = PlaceObjectEnv(**policy.env_kwargs())
    observation, _ = env.reset(seed=TEST_SEED_START)
    assert policy.act(observation) in range(4)
    env.close()


def test_wrong_relations_are_clear_errors():
    with pytest.raises(ValueError, match="non-empty subset"):
        PlaceObjectEnv(relations=("under",))
    with pytest.raises(ValueError, match="relation_weights"):
        PlaceObjectEnv(relations=("in", "on"), relation_weights=(1.0,))
    with pytest.raises(ValueError, match="invalid action"):
        env = PlaceObjectEnv(relations=RELATIONS)
        env.reset(seed=TEST_SEED_START)
        try:
            env.step(7)
        finally:
            env.close()


def test_embedding_goal_encoding_reads_the_instruction(tmp_path):
    from narrated.policy.checkpoint import load_policy
    from narrated.policy.train import Config, train

    env = PlaceObjectEnv(relations=RELATIONS, goal_encoding="embedding")
    layout = ObjectLayout(env.goal_features)
    first, info = env.reset(seed=TEST_SEED_START)
    again, _ = env.reset(seed=TEST_SEED_START)
    np.testing.assert_array_equal(first, again)  # the narrated training instruction is seeded by the episode
    told = PlaceObjectEnv(relations=RELATIONS, goal_encoding="embedding", instruction="put it to the left of the bowl")
    other, _ = told.reset(seed=TEST_SEED_START)
    assert not np.allclose(first[layout.goal], other[layout.goal]) and info["instruction"]
    env.close()
    told.close()
    config = Config(task="relations", goal_encoding="embedding", timesteps=40, learning_starts=20, batch_size=16,
                    buffer_size=200, output=tmp_path / "out", runs_dir=tmp_path / "runs", progress=False,
                    checkpoint_every=0)
    policy = load_policy(train(config).policy_dir)
    assert policy.goal_encoding == "embedding" and policy.env_kwargs()["goal_encoding"] == "embedding"
    with pytest.raises(ValueError, match="needs relations"):
        PlaceObjectEnv(goal_encoding="embedding")


def test_table2b_writes_a_row_per_relation_and_split(tmp_path):
    from narrated.policy.benchmark import Config, run

    run(Config(task="relations", obs=("object",), rewards=("oracle",), seeds=(0,), relations_timesteps=60,
               timesteps=60, test_episodes=1, curve_every=0, output=tmp_path))
    rows = (tmp_path / "table2b.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * len(RELATIONS) + 2  # header, the six-relation run, the "in" specialist
    table = (tmp_path / "table2b.md").read_text()
    assert "six relations (R_gt)" in table and '"in" specialist (R_gt)' in table and "(1 seed)" in table


def test_shipped_policy_carries_out_every_relation():
    # the package's default policy is the six-relation one and does what it is told on fixed test layouts
    # (a policy of random weights lands in the goal relation about a third of the time, directional ones included)
    from narrated.policy.evaluate import evaluate_relations
    from narrated.policy.instruct import load

    policy = load(None)
    assert policy.task == "relations" and policy.obs_mode == "object"
    success = evaluate_relations(policy.act, "object", 6)
    assert sum(success.values()) / len(success) >= 0.85, success
    for relation in RELATIONS:  # and none is left out
        assert (success[relation, "seen"] + success[relation, "unseen"]) / 2 >= 0.5, (relation, success)
