"""The oracle planner: the best of all 4^T action sequences by the ground-truth rule (the task's ceiling).

Where the subject lands depends only on where it is released, so the planner never simulates a
sequence twice, and only simulates the promising ones: it computes all 1024 release points from the
step schedule (cheaply, by kinematics), orders them by horizontal distance from the R_gt goal point
(`narrated.policy.rewards.oracle_goal`: the container centre for "in"), and drops the subject from each
in turn (`PlaceObjectEnv.try_sequence`, which restores the physics state) until the rule accepts the
episode's relation. Release points farther than `MAX_OFFSET` from the goal are never simulated.
"""

from __future__ import annotations

import itertools

import numpy as np

from narrated.config.choices import ObsMode, Split
from narrated.policy.envs.place import EPISODE_STEPS, release_offsets

#: Release points farther than this (m, horizontally) from the goal point are not tried, per relation
#: ("in" and "on" need the subject over the reference; a directional relation holds in a wide cone).
MAX_OFFSET = {"in": 0.04, "on": 0.05}
DIRECTIONAL_MAX_OFFSET = 0.08

ALL_SEQUENCES = np.array(list(itertools.product(range(4), repeat=EPISODE_STEPS)))


def plan(env, max_tries: int = 64) -> tuple[tuple[int, ...], bool, int]:
    """The oracle's action sequence for the env's current episode (just after `reset`).

    Args:
        env: a `PlaceObjectEnv` (unwrapped) at the start of an episode.
        max_tries: most drops simulated.

    Returns:
        (actions, success, drops simulated): the first sequence, nearest the R_gt goal point first, whose
        drop the rule accepts (or the nearest sequence when none does).
    """
    from narrated.policy.rewards import oracle_goal

    scene = env.scene
    start = scene.centre(env.subject)[:2]
    goal = oracle_goal(scene, env.episode, env.subject, env.reference)[:2]
    points = start + release_offsets(ALL_SEQUENCES)
    distance = np.linalg.norm(points - goal, axis=1)
    limit = MAX_OFFSET.get(env.episode.task.relation, DIRECTIONAL_MAX_OFFSET)
    order = [int(i) for i in np.argsort(distance, kind="stable") if distance[i] <= limit][:max_tries]
    if not order:
        return tuple(int(a) for a in ALL_SEQUENCES[int(np.argmin(distance))]), False, 0
    for tries, index in enumerate(order, start=1):
        if env.try_sequence(ALL_SEQUENCES[index]):
            return tuple(int(a) for a in ALL_SEQUENCES[index]), True, tries
    return tuple(int(a) for a in ALL_SEQUENCES[order[0]]), False, len(order)


def oracle_success_rate(split: Split, seeds, obs_mode: ObsMode = "object", relations: tuple[str, ...] | None = None,
                        task=None) -> dict:
    """Plan and then execute (through `env.step`) the oracle's sequence on each seed; the measured ceiling.

    `relations` None: the "in" task; else the six-relation family restricted to them (`task` fixes one).
    """
    from narrated.policy.envs.place import PlaceObjectEnv

    env = PlaceObjectEnv(obs_mode=obs_mode, split=split, relations=relations, task=task)
    successes, drops, failures = 0, 0, []
    try:
        for seed in seeds:
            env.reset(seed=int(seed))
            actions, _, tries = plan(env)
            drops += tries
            for action in actions:
                _, _, terminated, _, info = env.step(action)
            successes += bool(info["is_success"])
            if not info["is_success"]:
                failures.append(int(seed))
    finally:
        env.close()
    n = len(list(seeds))
    return {"split": split, "episodes": n, "success": successes / n, "mean_drops": drops / n,
            "failed_seeds": failures}
