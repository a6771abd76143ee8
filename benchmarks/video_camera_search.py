"""How the rollout videos' `viewing_camera` was chosen: the eye that shows the most of subject and reference.

States: `--episodes` test episodes of ``PlaceRelation-v0`` (all six relations; seen and unseen objects
alternately), driven by a greedy policy towards the reward's goal with a random move now and then
(`--explore`), so the held subject passes over and beside its reference across the region; a state is
taken after the reset, after each move and after the drop. In every state the arm is shown as the
videos show it (`TabletopScene.pose_arm_naturally`, the gripper turned by `DISPLAY_YAW`) and, for
comparison, as the env leaves it.

Candidates: an eye at `--distances` from a target (0, 0, `--target-heights`), at azimuth `--azimuths`
(degrees from +x, the default camera's side; positive towards -y, the robot's right) and elevation
`--elevations` (degrees above the table); each one's vertical field of view is fitted (`fit_fov`) so
the workspace region plus margins (`narrated.policy.video.view_extent`) fills a 16:9 frame.
Measured per candidate, in 160 x 90 segmentation renders: the mean visible pixels of subject and
reference with the arm present, and the arm's occlusion (visible pixels over those of the same objects
in a scene without a robot; mean and 5th percentile over states; the fingers always cover part of a
held subject). Chosen: the most pixels of subject plus reference among the eyes within `--max-azimuth`
of the default camera's direction (so "left of" and "behind" look as the sentence says: image left and
up), at least `--min-elevation` above the table (so forward and backward moves show), whose arm leaves
on average at least `--min-visible` of the subject in view.

Run: python benchmarks/video_camera_search.py [--episodes 12] [--top 8]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from narrated.goals import RELATIONS
from narrated.policy.envs.place import DIRECTIONS, STEP_SCHEDULE, TEST_SEED_START, PlaceObjectEnv, workspace_camera
from narrated.policy.video import DISPLAY_YAW, VIEW_EYE, VIEW_TARGET, view_extent, viewing_camera
from narrated.sim import TabletopScene
from narrated.sim.camera import Camera, fit_fov

SEARCH_SIZE = (160, 90)


def greedy_action(env, moves: int, rng: np.random.Generator, explore: float) -> int:
    """The move that brings the held subject nearest the goal (horizontally); at random with probability `explore`."""
    if rng.random() < explore:
        return int(rng.integers(len(DIRECTIONS)))
    held = env.scene.centre(env.subject)[:2]
    after = held + np.asarray(STEP_SCHEDULE[moves]) * DIRECTIONS
    return int(np.argmin(np.linalg.norm(after - env.goal_position[:2], axis=1)))


def candidates(azimuths, elevations, distances, heights) -> list[dict]:
    """Each candidate eye: its camera at the search size, azimuth and a description."""
    found = []
    aspect = SEARCH_SIZE[0] / SEARCH_SIZE[1]
    for az, el, dist, height in itertools.product(azimuths, elevations, distances, heights):
        a, e = np.radians(az), np.radians(el)
        target = (0.0, 0.0, float(height))
        offset = dist * np.array([np.cos(e) * np.cos(a), -np.cos(e) * np.sin(a), np.sin(e)])
        eye = tuple(np.round(np.asarray(target) + offset, 3).tolist())
        camera = Camera(*SEARCH_SIZE, eye=eye, target=target, fov=fit_fov(eye, target, view_extent(), aspect))
        found.append({"camera": camera, "azimuth": az, "elevation": el,
                      "name": f"az {az:+.0f} el {el:.0f} d {dist:.2f} z {height}"})
    return found


def visible(view, handles) -> np.ndarray:
    return np.array([(view.segmentation == h).sum() for h in handles], dtype=float)


class ArmlessTwin:
    """A scene without a robot that copies the env's objects' poses, for the unoccluded pixel counts."""

    def __init__(self) -> None:
        self.scene = TabletopScene(with_robot=False)
        self.bodies: dict[tuple[str, str], int] = {}

    def copy(self, env, handles) -> list[int]:
        for body in self.bodies.values():
            self.scene.set_pose(body, (5.0, 5.0, -5.0 - body), (0, 0, 0, 1))
        copies = []
        for handle in handles:
            obj = env.scene.objects[handle]
            key = (obj.name, obj.color)
            if key not in self.bodies:
                self.bodies[key] = self.scene.add_object(obj.name, (0.0, 0.0), color=obj.color)
            self.scene.set_pose(self.bodies[key], *env.scene.pose(handle))
            copies.append(self.bodies[key])
        return copies


def measure(cameras: list[Camera], episodes: int, explore: float, seed: int, yaw: float) -> tuple[np.ndarray, ...]:
    """Visible pixels (states, cameras, 2) of subject and reference: with the arm as the videos show it
    (`TabletopScene.pose_arm_naturally`, gripper turned by `yaw`), with the env's arm, and without an arm."""
    rng = np.random.default_rng(seed)
    envs = {split: PlaceObjectEnv(split=split, relations=RELATIONS) for split in ("seen", "unseen")}
    twin = ArmlessTwin()
    shown, envs_arm, without = [], [], []
    for index in range(episodes):
        env = envs["seen" if index % 2 == 0 else "unseen"]
        env.reset(seed=TEST_SEED_START + index)
        for moves in range(6):
            if moves:
                env.step(greedy_action(env, moves - 1, rng, explore))
            handles = [env.subject, env.reference]
            copies = twin.copy(env, handles)
            envs_arm.append([visible(env.scene.render(camera=c), handles) for c in cameras])
            with env.scene.snapshot():
                env.scene.pose_arm_naturally(yaw=yaw)
                shown.append([visible(env.scene.render(camera=c), handles) for c in cameras])
            without.append([visible(twin.scene.render(camera=c), copies) for c in cameras])
    return np.array(shown), np.array(envs_arm), np.array(without)


def fractions(visible_px: np.ndarray, unoccluded: np.ndarray) -> np.ndarray:
    """Visible over unoccluded pixels (states, ..., 2); 1 where an object is out of view either way."""
    return np.where(unoccluded > 0, visible_px / np.maximum(unoccluded, 1), 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--explore", type=float, default=0.3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--top", type=int, default=8)
    parser.add_argument("--azimuths", type=float, nargs="+", default=[-30, -15, 0, 15, 30])
    parser.add_argument("--elevations", type=float, nargs="+", default=[15, 25, 35, 45, 55])
    parser.add_argument("--distances", type=float, nargs="+", default=[0.8, 1.2])
    parser.add_argument("--target-heights", type=float, nargs="+", default=[0.1, 0.15])
    parser.add_argument("--display-yaw", type=float, default=float(np.degrees(DISPLAY_YAW)),
                        help="degrees the shown gripper is turned (the videos': DISPLAY_YAW)")
    parser.add_argument("--max-azimuth", type=float, default=15.0)
    parser.add_argument("--min-elevation", type=float, default=25.0)
    parser.add_argument("--min-visible", type=float, default=0.75)
    args = parser.parse_args()
    started = time.perf_counter()
    grid = candidates(args.azimuths, args.elevations, args.distances, args.target_heights)
    grid.append({"camera": viewing_camera(*SEARCH_SIZE), "azimuth": None, "name": "chosen viewing_camera"})
    grid.append({"camera": workspace_camera(256, 256), "azimuth": None,
                 "name": "old video camera (workspace_camera, 256 x 256, the env's arm)"})
    shown, envs_arm, without = measure([c["camera"] for c in grid], args.episodes, args.explore, args.seed,
                                       np.radians(args.display_yaw))
    shown[:, -1] = envs_arm[:, -1]  # the old videos showed the env's arm
    seen = fractions(shown, without)
    # pixels per 160 x 90 image, so the old 256 x 256 camera compares
    scale = np.array([SEARCH_SIZE[0] * SEARCH_SIZE[1] / (c["camera"].width * c["camera"].height) for c in grid])
    shown = shown * scale[None, :, None]
    totals = shown.sum(axis=2).mean(axis=0)
    low = np.percentile(seen[:, :, 0], 5, axis=0)
    print(f"{shown.shape[0]} states from {args.episodes} episodes, {len(grid) - 2} candidate eyes, "
          f"{SEARCH_SIZE[0]} x {SEARCH_SIZE[1]} renders, gripper shown turned {args.display_yaw:.0f} deg")
    print("pixels: mean visible subject + reference (subject, reference), per 160 x 90 image; visible fraction "
          "of the subject: mean / 5th percentile, shown arm then the env's arm")
    order = [k for k in np.argsort(-totals) if grid[k]["azimuth"] is not None]
    kept = [k for k in order if abs(grid[k]["azimuth"]) <= args.max_azimuth
            and grid[k]["elevation"] >= args.min_elevation and seen[:, k, 0].mean() >= args.min_visible]
    for k in [*order[: args.top], *[k for k in kept[:3] if k not in order[: args.top]], len(grid) - 2, len(grid) - 1]:
        camera, env_seen = grid[k]["camera"], fractions(envs_arm[:, k], without[:, k])[:, 0]
        mark = " <- best kept" if kept and k == kept[0] else ""
        print(f"  {grid[k]['name']}: eye {camera.eye} target {camera.target} fov {camera.fov:.1f}: "
              f"{totals[k]:.0f} px {np.round(shown[:, k].mean(axis=0), 0)}; subject "
              f"{seen[:, k, 0].mean():.2f} / {low[k]:.2f}, env's arm {env_seen.mean():.2f} / "
              f"{np.percentile(env_seen, 5):.2f}{mark}")
    print(f"kept (|azimuth| <= {args.max_azimuth:.0f}, elevation >= {args.min_elevation:.0f}, subject visible "
          f">= {args.min_visible} on average): "
          f"{len(kept)} of {len(order)}; chosen: eye {VIEW_EYE} target {VIEW_TARGET}; "
          f"{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
