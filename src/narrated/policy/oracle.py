"""The oracle planner: the best of all 4^T action sequences by the ground-truth rule (the task's ceiling).

Where the subject lands depends only on where it is released, so the planner never simulates a
sequence twice, and only simulates the promising ones: it computes all 1024 release points from the
step schedule (cheaply, by kinematics), orders them by horizontal distance from the container centre,
and drops the subject from each in turn (restoring the saved physics state in between) until the rule
says ``in``. Release points farther than `MAX_OFFSET` from the container cannot land inside and are
never simulated.
"""

from __future__ import annotations

import itertools

import numpy as np

from narrated.policy.envs.place import EPISODE_STEPS, release_offsets

#: Release points farther than this (m, horizontally) from the container centre are not tried.
MAX_OFFSET = 0.04

ALL_SEQUENCES = np.array(list(itertools.product(range(4), repeat=EPISODE_STEPS)))


def plan(env, max_tries: int = 64) -> tuple[tuple[int, ...], bool, int]:
    """The oracle's action sequence for the env's current episode (just after `reset`).

    Args:
        env: a `PlaceObjectEnv` (unwrapped) at the start of an episode.
        max_tries: most drops simulated.

    Returns:
        (actions, success, drops simulated): the first sequence, nearest first, whose drop the rule
        calls ``in`` (or the nearest sequence when none does).
    """
    scene = env.scene
    p, cid = scene._p, scene.client
    start = scene.centre(env.subject)[:2]
    container = np.asarray(env.episode.container_xy)
    points = start + release_offsets(ALL_SEQUENCES)
    distance = np.linalg.norm(points - container, axis=1)
    order = [int(i) for i in np.argsort(distance, kind="stable") if distance[i] <= MAX_OFFSET][:max_tries]
    if not order:
        return tuple(int(a) for a in ALL_SEQUENCES[int(np.argmin(distance))]), False, 0
    state = p.saveState(physicsClientId=cid)
    saved_t, saved_target = env._t, env._gripper_target.copy()
    try:
        for tries, index in enumerate(order, start=1):
            p.restoreState(stateId=state, physicsClientId=cid)
            scene.grasp(env.subject)
            env._t, env._gripper_target = saved_t, saved_target.copy()
            for action in ALL_SEQUENCES[index]:
                env.move(int(action))
                env._t += 1
            env.drop()
            if env.is_success():
                return tuple(int(a) for a in ALL_SEQUENCES[index]), True, tries
        return tuple(int(a) for a in ALL_SEQUENCES[order[0]]), False, len(order)
    finally:
        p.restoreState(stateId=state, physicsClientId=cid)
        p.removeState(state, physicsClientId=cid)
        scene.grasp(env.subject)
        env._t, env._gripper_target = saved_t, saved_target


def oracle_success_rate(split: str, seeds, obs_mode: str = "object") -> dict:
    """Plan and then execute (through `env.step`) the oracle's sequence on each seed; the measured ceiling."""
    from narrated.policy.envs.place import PlaceObjectEnv

    env = PlaceObjectEnv(obs_mode=obs_mode, split=split)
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
    return {"split": split, "episodes": n, "success": successes / n, "mean_drops": drops / n, "failed_seeds": failures}
