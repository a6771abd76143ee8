"""What a cluttered scene of `PlaceObjectEnv` is made of: the objects a caller lays out, and the pick.

A chain of goals (`narrated.policy.chain`) puts every object its sentence names on the table, plus
distractors, as `Placed` objects in `PlaceObjectEnv.reset`'s options; each goal's subject is then grasped
where it stands and carried to the hold pose along `pick_path` (the scripted teacher's approach, grasp,
lift and carry, `narrated.sim.teacher`), so the placement policy starts from the state it was trained
from, whatever the scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Frames of each leg of the pick: approach above the subject, down to it, lift, carry to the hold pose.
PICK_FRAMES = (3, 1, 2, 4)
#: Height (m) above the subject's top the gripper approaches from.
APPROACH_HEIGHT = 0.05


@dataclass(frozen=True)
class Placed:
    """One object of a cluttered scene.

    Attributes:
        key: what names it in the scene, unique (e.g. ``"red box"``; two boxes have two keys).
        name: catalogue name.
        color: colour (a name of `narrated.sim.assets.COLORS`).
        xy: its centre on the table (m).
        yaw: rad.
    """

    key: str
    name: str
    color: str
    xy: tuple[float, float]
    yaw: float = 0.0


def pick_path(start, aabb, hold_centre) -> tuple[list[np.ndarray], int]:
    """The gripper's way from `start` to grasp a body with bounding box `aabb` and carry its centre to `hold_centre`.

    Returns:
        (the fingertip positions in order, the index of the one where the gripper closes).
    """
    low, high = (np.asarray(v, float) for v in aabb)
    top = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, high[2]])
    half = (high[2] - low[2]) / 2
    hold = np.asarray(hold_centre, float) + np.array([0.0, 0.0, half])
    lifted = np.array([top[0], top[1], hold[2]])
    legs = ((np.asarray(start, float), top + [0.0, 0.0, APPROACH_HEIGHT]), (None, top), (None, lifted), (None, hold))
    path: list[np.ndarray] = []
    grasp_at = 0
    for (begin, end), frames in zip(legs, PICK_FRAMES, strict=True):
        begin = path[-1] if begin is None else begin
        for step in range(1, frames + 1):
            t = step / frames
            path.append(begin + (end - begin) * t * t * (3 - 2 * t))
        if end is top:
            grasp_at = len(path) - 1
    return path, grasp_at
