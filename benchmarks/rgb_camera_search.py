"""How `observation_camera` was chosen: a grid search for the most pixels per cm of a 72 x 72 view.

A candidate camera looks along -x from the side opposite the robot (eye (ex, 0, ez), target (tx, 0, tz),
vertical field of view fov). It is kept if the container region plus 3 cm margins (x within +-10.5 cm,
y within +-23 cm) projects inside the image at the table (0 and 4 cm) and around the hold height (18
and 22 cm); its score is the smallest of its pixels per cm across (y) and in depth (x), at the table
and at the hold height, at the region's centre. Prints the best candidates, the workspace camera and
the chosen observation camera. The best overall look nearly straight down (eye x ~0.2 m), where the
gripper and the arm's last links hide the held subject in the renders; the observation camera is the
best with its eye at least 0.45 m out, which sees the subject in front of the arm.

Run: python benchmarks/rgb_camera_search.py [--top 5]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from narrated.policy.envs.place import HOLD_HEIGHT, OBS_IMAGE_SIZE, observation_camera, workspace_camera
from narrated.sim.camera import Camera

EXTENT = np.array([[x, y, z] for x in (-0.105, 0.105) for y in (-0.23, 0.23) for z in (0.0, 0.04, 0.18, 0.22)])


def pixels_per_cm(camera: Camera) -> np.ndarray | None:
    """(across, in depth) at the table, then at the hold height; None if the region leaves the image."""
    pixels = camera.world_to_pixel(EXTENT)
    if pixels.min() < 1 or pixels.max() > OBS_IMAGE_SIZE - 1:
        return None
    rates = []
    for z in (0.0, HOLD_HEIGHT):
        points = camera.world_to_pixel(np.array([[0, 0, z], [0, 0.01, z], [0.01, 0, z]]))
        rates += list(np.linalg.norm(points[1:] - points[0], axis=1))
    return np.array(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=5)
    args = parser.parse_args()
    grid = itertools.product(np.arange(0.2, 0.9, 0.05), np.arange(0.4, 1.2, 0.05), np.arange(-0.1, 0.11, 0.025),
                             (0.0, 0.05, 0.1), range(26, 50, 2))
    found = []
    for ex, ez, tx, tz, fov in grid:
        camera = Camera(OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, eye=(ex, 0.0, ez), target=(tx, 0.0, tz), fov=float(fov))
        rates = pixels_per_cm(camera)
        if rates is not None:
            found.append((rates.min(), (round(float(ex), 2), round(float(ez), 2), round(float(tx), 3), tz, fov), rates))
    found.sort(key=lambda item: -item[0])
    print(f"{len(found)} cameras keep the region in view; px/cm = across, depth at the table, then at 20 cm")
    for score, (ex, ez, tx, tz, fov), rates in found[: args.top]:
        print(f"  eye ({ex}, 0, {ez}) target ({tx}, 0, {tz}) fov {fov}: min {score:.2f}, {np.round(rates, 2)}")
    eye_behind = [item for item in found if item[1][0] >= 0.45]  # farther out: the held subject stays in front
    if eye_behind:
        score, params, rates = eye_behind[0]
        print(f"best with eye x >= 0.45 m: {params}: min {score:.2f}, {np.round(rates, 2)}")
    for name, make in (("workspace_camera", workspace_camera), ("observation_camera", observation_camera)):
        rates = pixels_per_cm(make(OBS_IMAGE_SIZE, OBS_IMAGE_SIZE))
        print(f"{name}: {'region out of view' if rates is None else np.round(rates, 2)}")


if __name__ == "__main__":
    main()
