"""Evaluation: success rate by the ground-truth rule over held-out test episodes (seeds >= TEST_SEED_START)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from narrated.seeds import TEST_SEED_START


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
