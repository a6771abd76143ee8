"""Evaluation: success rate by the ground-truth rule over held-out test episodes (seeds >= TEST_SEED_START).

One place for every policy evaluation: `evaluate` (one env), `evaluate_in` (``PlaceObject-v0``, seen and
unseen objects), `evaluate_relations` (the six-relation family per relation and split), and `load_scorer`
(R_d's reward detector of a run). Training (`narrated.policy.train`), Table 2 (`narrated.policy.benchmark`)
and Table 2b (`narrated.policy.table2b`) all evaluate through these.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from narrated.goals import RELATIONS
from narrated.policy.envs.place import PlaceObjectEnv
from narrated.reward.detector import RewardDetector
from narrated.seeds import TEST_SEED_START

#: The object splits every table reports: the training assets and the held-out ones.
SPLITS = ("seen", "unseen")


def evaluate(act: Callable, env, episodes: int = 200, seed_start: int = TEST_SEED_START) -> float:
    """Success rate of a greedy policy on test episodes ``seed_start, seed_start + 1, ...``.

    Args:
        act: observation -> action.
        env: a `PlaceObjectEnv` (its split and observation mode decide what is evaluated); the reward
            provider is not consulted for success, the ground-truth rule is.
        episodes: number of test episodes.
        seed_start: first episode seed.
    """
    successes = 0
    for index in range(episodes):
        observation, _ = env.reset(seed=seed_start + index)
        terminated = False
        while not terminated:
            observation, _, terminated, _, info = env.step(act(observation))
        successes += bool(info["is_success"])
    return successes / episodes


def sb3_actor(model) -> Callable:
    """observation -> greedy action of an SB3 model."""
    return lambda observation: int(np.asarray(model.predict(observation, deterministic=True)[0]))


def evaluate_relations(act, obs_mode: str, episodes: int, relations=RELATIONS, seed_start: int | None = None,
                       goal_encoding: str = "onehot", splits=SPLITS) -> dict:
    """{(relation, split): success by the rule} of a six-relation policy, `episodes` test episodes each."""
    success = {}
    for relation in relations:
        for split in splits:
            env = PlaceObjectEnv(obs_mode=obs_mode, split=split, relations=(relation,), goal_encoding=goal_encoding)
            try:
                start = TEST_SEED_START if seed_start is None else seed_start
                success[relation, split] = evaluate(act, env, episodes, start)
            finally:
                env.close()
    return success


def evaluate_in(act, obs_mode: str, episodes: int) -> dict[str, float]:
    """{split: success by the rule} of an "in" policy on ``PlaceObject-v0``'s test episodes, seen and unseen."""
    success = {}
    for split in SPLITS:
        env = PlaceObjectEnv(obs_mode=obs_mode, split=split)
        try:
            success[split] = evaluate(act, env, episodes)
        finally:
            env.close()
    return success


def load_scorer(reward: str, detector: str | Path | None) -> RewardDetector | None:
    """The `RewardDetector` at `detector` for R_d and R_d+progress (None for R_gt, or to let training load the
    shipped one)."""
    if reward not in ("learned", "learned-dense") or detector is None:
        return None
    return RewardDetector.load(detector)
