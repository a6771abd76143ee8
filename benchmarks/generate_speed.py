"""Generator speed against raw TinyRenderer speed, for the same scene and image size.

    python benchmarks/generate_speed.py [--image-size 128] [--videos 2] [--workers 1]

Raw speed: `getCameraImage` (with the segmentation mask the generator needs) of a teacher scene
(table, robot, 3-4 assets), nothing else. Generator speed: frames written per second by
`generate_dataset` (teacher, physics, IK, planning, mp4 encoding, parquet), one worker unless told.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def raw_render_fps(image_size: int, frames: int = 300) -> float:
    from narrated.sim import TabletopScene
    from narrated.sim.teacher import TeacherConfig, setup_scene

    with TabletopScene(image_size=(image_size, image_size)) as scene:
        setup_scene(scene, TeacherConfig(), np.random.default_rng(0))
        scene.render()
        start = time.perf_counter()
        for _ in range(frames):
            scene.render()
        return frames / (time.perf_counter() - start)


def arm_costs(image_size: int, frames: int = 100) -> dict[str, float]:
    """Seconds per frame: render alone, kinematic IK arm + render, motor-driven arm (24 physics steps) + render."""
    from narrated.sim import TabletopScene
    from narrated.sim.scene import ARM_JOINTS, DOWN, END_EFFECTOR_LINK, GRIPPER_LENGTH
    from narrated.sim.teacher import TeacherConfig, setup_scene

    with TabletopScene(image_size=(image_size, image_size)) as scene:
        setup_scene(scene, TeacherConfig(), np.random.default_rng(0))
        p, cid = scene._p, scene.client
        path = [np.array([0.1 * np.cos(t), 0.15 * np.sin(t), 0.12]) for t in np.linspace(0, 2 * np.pi, frames)]
        timings = {}
        start = time.perf_counter()
        for _ in path:
            scene.render()
        timings["render"] = (time.perf_counter() - start) / frames
        start = time.perf_counter()
        for point in path:
            scene.move_gripper(point)
            scene.render()
        timings["kinematic"] = (time.perf_counter() - start) / frames
        down = p.getQuaternionFromEuler(DOWN)
        start = time.perf_counter()
        for point in path:
            target = (point[0], point[1], point[2] + GRIPPER_LENGTH)
            joints = p.calculateInverseKinematics(scene.robot, END_EFFECTOR_LINK, target, down, maxNumIterations=50,
                                                  physicsClientId=cid)
            p.setJointMotorControlArray(scene.robot, list(ARM_JOINTS), p.POSITION_CONTROL,
                                        targetPositions=list(joints[:7]), forces=[300] * 7, physicsClientId=cid)
            for _ in range(24):
                p.stepSimulation(physicsClientId=cid)
            scene.render()
        timings["motor"] = (time.perf_counter() - start) / frames
        return timings


def generator_fps(image_size: int, videos: int, workers: int) -> tuple[float, int]:
    from narrated.demos.generate import Config, generate_dataset

    out = Path(tempfile.mkdtemp(prefix="nvd-bench-"))
    try:
        config = Config(out=out, videos=videos, seed=0, image_size=image_size, workers=workers)
        start = time.perf_counter()
        summary = generate_dataset(config, progress=False)
        return summary["frames"] / (time.perf_counter() - start), summary["frames"]
    finally:
        shutil.rmtree(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--videos", type=int, default=2)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    raw = raw_render_fps(args.image_size)
    arm = arm_costs(args.image_size)
    generated, frames = generator_fps(args.image_size, args.videos, args.workers)
    print(f"command: python {' '.join(sys.argv)}")
    print(f"image {args.image_size}x{args.image_size}, {args.workers} worker(s), {frames} frames generated")
    print(f"raw TinyRenderer (with segmentation): {raw:7.1f} frames/s")
    print(f"generator (everything, written to disk): {generated:7.1f} frames/s")
    print(f"ratio generator / raw render: {generated / raw:.2f} (target >= 0.70 with one worker)")
    print(f"per frame: render {arm['render'] * 1e3:.1f} ms; kinematic IK arm + render {arm['kinematic'] * 1e3:.1f} ms; "
          f"motor-driven arm (24 physics steps) + render {arm['motor'] * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
