"""Env speed: episodes per second for `object` and `rgb` observations against the raw ceiling.

The ceiling, measured in the same run on the same scene: the renders an episode needs (T + 1 at the
observation's render size and kind -- `RGB_SUPERSAMPLE` times 72 for `rgb`; none for the default
projected boxes of `object`) plus the drop's physics
steps and the T inverse-kinematics moves, timed as bare PyBullet calls. Also the vectorised option
(SubprocVecEnv) for training and, with ``--learned``, the cost of the learned reward per episode
(analysis-by-synthesis goal + the detector on the final render) with the shipped detector.

    python benchmarks/policy_speed.py --episodes 40 [--learned]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from narrated.policy.envs.place import BOX_RENDER_SIZE, EPISODE_STEPS, RGB_RENDER_SIZE, PlaceObjectEnv


def env_rate(obs_mode: str, episodes: int, box_source: str = "projected", reward="oracle") -> tuple[float, int]:
    env = PlaceObjectEnv(obs_mode=obs_mode, box_source=box_source, reward=reward)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    physics_steps = 0
    start = time.perf_counter()
    for _ in range(episodes):
        env.reset()
        for _ in range(EPISODE_STEPS):
            env.step(int(rng.integers(4)))
    rate = episodes / (time.perf_counter() - start)
    # the drop's physics steps, to time them bare below
    env.reset(seed=1)
    for _ in range(EPISODE_STEPS - 1):
        env.step(0)
    env.scene.release()
    physics_steps = env.scene.settle(max_steps=360)
    env.close()
    return rate, physics_steps


def ceiling(obs_mode: str, episodes: int, physics_steps: int, renders: int = EPISODE_STEPS + 1) -> float:
    env = PlaceObjectEnv(obs_mode=obs_mode)
    env.reset(seed=0)
    scene, p = env.scene, env.scene._p
    camera = env._rgb_camera if obs_mode == "rgb" else env._box_camera
    flags = p.ER_NO_SEGMENTATION_MASK if obs_mode == "rgb" else 0
    start = time.perf_counter()
    for _ in range(episodes):
        for _ in range(renders):
            p.getCameraImage(camera.width, camera.height, viewMatrix=camera.view_matrix,
                             projectionMatrix=camera.projection_matrix, renderer=p.ER_TINY_RENDERER, shadow=0,
                             flags=flags, physicsClientId=scene.client)
        for _ in range(EPISODE_STEPS):
            p.calculateInverseKinematics(scene.robot, 6, (0.0, 0.0, 0.4), maxNumIterations=50,
                                         physicsClientId=scene.client)
        for _ in range(physics_steps):
            p.stepSimulation(physicsClientId=scene.client)
    rate = episodes / (time.perf_counter() - start)
    env.close()
    return rate


def vectorised_rate(obs_mode: str, n_envs: int, episodes: int) -> float:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from narrated.policy.train import Config, make_env_fn

    config = Config(obs=obs_mode)
    vec = SubprocVecEnv([make_env_fn(config, rank=i) for i in range(n_envs)])
    vec.reset()
    start = time.perf_counter()
    for _ in range(episodes * EPISODE_STEPS // n_envs):
        vec.step(np.zeros(n_envs, dtype=int))
    rate = episodes / (time.perf_counter() - start)
    vec.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--n-envs", type=int, default=2, help="subprocess envs for the vectorised rate (0: skip)")
    parser.add_argument("--learned", action="store_true", help="also time the learned reward (loads the detector)")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    for obs_mode, box_source in (("object", "projected"), ("object", "render"), ("rgb", "projected")):
        rate, steps = env_rate(obs_mode, args.episodes, box_source)
        renders = 0 if (obs_mode, box_source) == ("object", "projected") else EPISODE_STEPS + 1
        top = ceiling(obs_mode, args.episodes, steps, renders)
        size = RGB_RENDER_SIZE if obs_mode == "rgb" else BOX_RENDER_SIZE
        name = f"{obs_mode}/{box_source}" if obs_mode == "object" else obs_mode
        print(f"{name:16s}: {rate:5.1f} episodes/s; ceiling {top:5.1f} ({renders} renders at "
              f"{size}px, {steps} physics steps, {EPISODE_STEPS} IK) -> {rate / top:.2f} of the ceiling")
        if args.n_envs > 1 and box_source == "projected":
            print(f"{obs_mode:6s}: {vectorised_rate(obs_mode, args.n_envs, args.episodes):5.1f} episodes/s with "
                  f"{args.n_envs} SubprocVecEnv workers")
    if args.learned:
        rate, _ = env_rate("object", args.episodes, reward="learned")
        print(f"object, R_d       : {rate:5.1f} episodes/s (synthesis of 32 placements + detector on the final render)")


if __name__ == "__main__":
    main()
