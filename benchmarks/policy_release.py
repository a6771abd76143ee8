"""Where a trained policy releases, per subject: success, and distance from the container's centre.

For each test episode (seeds 10^9, 10^9 + 1, ...): the release point of the subject's centre (its
start plus the gripper's moves), its distance to the true container centre, and the best distance any
of the 4^5 action sequences reaches. Per subject: success rate, median best distance, median and 90th
percentile of the policy's distance, and the median distance of its failures. This is how the unseen
container's offset bias was found (docs/policy.md).

Run: python benchmarks/policy_release.py checkpoints/policy/object-oracle-seed0 --split unseen --episodes 200
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.place import EPISODE_STEPS, TEST_SEED_START, PlaceObjectEnv, release_offsets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="a policy folder written by `narrated train-policy` (object observations)")
    parser.add_argument("--split", choices=("seen", "unseen"), default="unseen")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    policy = load_policy(args.policy)
    if policy.obs_mode != "object":
        raise SystemExit(f"{args.policy}: an {policy.obs_mode!r} policy; this analysis reads object observations")
    env = PlaceObjectEnv(obs_mode="object", split=args.split, reward="oracle")
    every_release = release_offsets(np.array(list(itertools.product(range(4), repeat=EPISODE_STEPS))))
    rows: dict[str, list[tuple[float, float, float]]] = {}
    for index in range(args.episodes):
        observation, _ = env.reset(seed=TEST_SEED_START + index)
        start = env.scene.centre(env.subject)[:2].copy()
        gripper = env._gripper_target[:2].copy()
        centre = np.asarray(env.episode.container_xy)
        best = np.linalg.norm(start + every_release - centre, axis=1).min()
        terminated = False
        while not terminated:
            observation, _, terminated, _, info = env.step(policy.act(observation))
        released = start + env._gripper_target[:2] - gripper
        rows.setdefault(env.episode.task.subject, []).append(
            (float(info["is_success"]), 100 * best, 100 * float(np.linalg.norm(released - centre))))
    env.close()
    print(f"command: python benchmarks/policy_release.py {args.policy} --split {args.split} "
          f"--episodes {args.episodes}")
    print("subject | episodes | success | best cm (median) | policy cm (median) | policy cm (p90) | failures cm")
    for subject, values in rows.items():
        values = np.asarray(values)
        failed = values[values[:, 0] == 0, 2]
        failures = f"{np.median(failed):.2f}" if len(failed) else "-"
        print(f"{subject} | {len(values)} | {values[:, 0].mean():.3f} | {np.median(values[:, 1]):.2f} | "
              f"{np.median(values[:, 2]):.2f} | {np.percentile(values[:, 2], 90):.2f} | {failures}")


if __name__ == "__main__":
    main()
