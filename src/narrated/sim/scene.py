"""The PyBullet tabletop world: a table, a Kuka IIWA with gripper, objects, containers and a fixed camera.

Every PyBullet call passes ``physicsClientId`` so that several scenes live in one process.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from narrated.sim import relations as rules
from narrated.sim.assets import COLORS, WALL_THICKNESS, AssetSpec, asset, wall_boxes
from narrated.sim.camera import Camera

TABLE_HEIGHT = 0.626  # pybullet_data's table.urdf top surface, which we put at z = 0
ROBOT_BASE = (-0.55, 0.0, 0.0)
END_EFFECTOR_LINK = 6
#: Vertical distance from the IIWA's last link to the middle of the closed gripper's fingertips (m).
GRIPPER_LENGTH = 0.21
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = {8: -1, 11: 1}  # joint index -> sign of "open"
DOWN = (0.0, math.pi, 0.0)
#: Where the arm rests between demonstrations: high, out of the workspace's middle.
REST_POSITION = (-0.3, 0.3, 0.4)
#: The elbow-up arm posture (joint angles, rad) that `TabletopScene.pose_arm_naturally` keeps close to.
NATURAL_ARM_POSE = (0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0)
#: The gripper's unpowered joints nothing resets (its turn on the arm, the two fingertips): they swing as physics steps.
FREE_GRIPPER_JOINTS = (7, 10, 13)


@dataclass(frozen=True)
class SceneObject:
    """An object or container placed in a scene.

    Attributes:
        handle: PyBullet body id.
        spec: its catalogue entry.
        color: colour name.
    """

    handle: int
    spec: AssetSpec
    color: str
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Extents (m) of its AABB at yaw 0."""

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def label(self) -> str:
        """The detector-style label, e.g. "red box"."""
        return f"{self.color} {self.spec.name}"


@dataclass
class View:
    """One render of the scene.

    Attributes:
        rgb: (H, W, 3) uint8 image.
        segmentation: (H, W) int32 body id per pixel (-1 background), or None.
        boxes: {handle: (x1, y1, x2, y2)} tight pixel boxes of each visible object (x2, y2 exclusive).
        labels: {handle: label} for the objects in `boxes`.
    """

    rgb: np.ndarray
    segmentation: np.ndarray | None
    boxes: dict[int, tuple[float, float, float, float]]
    labels: dict[int, str]

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.rgb.shape[1], self.rgb.shape[0]


class TabletopScene:
    """A tabletop world in its own PyBullet client.

    Args:
        image_size: (width, height) of renders.
        seed: seed of `self.rng`, from which every random choice of the scene is drawn.
        gui: open PyBullet's GUI (needs a screen) instead of DIRECT mode.
        with_robot: load the Kuka IIWA with its gripper.
        camera: the camera; default `Camera` at `image_size`.
        time_step: physics time step (s).
    """

    def __init__(
        self,
        image_size: tuple[int, int] = (128, 128),
        seed: int = 0,
        gui: bool = False,
        with_robot: bool = True,
        camera: Camera | None = None,
        time_step: float = 1 / 240,
    ) -> None:
        import pybullet as p
        import pybullet_data

        self._p = p
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.rng = np.random.default_rng(seed)
        self.camera = camera or Camera(width=image_size[0], height=image_size[1])
        self.time_step = time_step
        self.objects: dict[int, SceneObject] = {}
        self._held: tuple[int, np.ndarray] | None = None
        self._arm_pose: list[float] = []
        self._finger_pose: float = 0.35
        cid = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(time_step, physicsClientId=cid)
        self.table = p.loadURDF("table/table.urdf", [0.0, 0.0, -TABLE_HEIGHT], useFixedBase=True, physicsClientId=cid)
        self.robot: int | None = None
        if with_robot:
            self.robot = p.loadSDF("kuka_iiwa/kuka_with_gripper2.sdf", physicsClientId=cid)[0]
            p.resetBasePositionAndOrientation(self.robot, ROBOT_BASE, (0, 0, 0, 1), physicsClientId=cid)
            for joint in range(p.getNumJoints(self.robot, physicsClientId=cid)):
                p.setCollisionFilterGroupMask(self.robot, joint, 0, 0, physicsClientId=cid)
                p.setJointMotorControl2(self.robot, joint, p.VELOCITY_CONTROL, force=0, physicsClientId=cid)
            p.setCollisionFilterGroupMask(self.robot, -1, 0, 0, physicsClientId=cid)
            self.move_gripper(REST_POSITION)
            self.open_gripper(True)

    # ------------------------------------------------------------------------------------------ objects

    def add_object(
        self,
        name: str,
        position: tuple[float, float] | tuple[float, float, float],
        yaw: float = 0.0,
        color: str | None = None,
    ) -> int:
        """Add a catalogue asset and return its handle.

        Args:
            name: catalogue name or synonym ("duck", "box", "rubber duck").
            position: (x, y) of the AABB centre on the table, the body resting on it; or (x, y, z) to put
                the AABB centre at that height.
            yaw: rotation about +z (rad).
            color: a name from `COLORS`; the asset's default colour if None.
        """
        spec = asset(name)
        color = color or spec.default_color
        if color not in COLORS:
            raise ValueError(f"unknown colour {color!r}; known colours: {', '.join(COLORS)}")
        handle = self._create_body(spec)
        p, cid = self._p, self.client
        for link in range(-1, p.getNumJoints(handle, physicsClientId=cid)):
            p.changeVisualShape(handle, link, rgbaColor=COLORS[color], textureUniqueId=-1, physicsClientId=cid)
        p.changeDynamics(handle, -1, lateralFriction=0.8, rollingFriction=0.001, spinningFriction=0.001,
                         physicsClientId=cid)
        low, high = p.getAABB(handle, physicsClientId=cid)
        size = tuple(float(top - bottom) for bottom, top in zip(low, high, strict=True))
        self.objects[handle] = SceneObject(handle, spec, color, size)
        self.place(handle, position, yaw)
        return handle

    def _create_body(self, spec: AssetSpec) -> int:
        p, cid = self._p, self.client
        if spec.urdf is not None:
            return p.loadURDF(spec.urdf, globalScaling=spec.scale, physicsClientId=cid)
        if spec.primitive == "sphere":
            shapes = dict(shapeType=p.GEOM_SPHERE, radius=spec.dims[0])
            collision = p.createCollisionShape(**shapes, physicsClientId=cid)
            visual = p.createVisualShape(**shapes, physicsClientId=cid)
        elif spec.primitive == "cylinder":
            collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=spec.dims[0], height=spec.dims[1],
                                               physicsClientId=cid)
            visual = p.createVisualShape(p.GEOM_CYLINDER, radius=spec.dims[0], length=spec.dims[1],
                                         physicsClientId=cid)
        elif spec.primitive == "box":
            collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=spec.dims, physicsClientId=cid)
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=spec.dims, physicsClientId=cid)
        else:
            boxes = wall_boxes(spec)
            kwargs = dict(
                shapeTypes=[p.GEOM_BOX] * len(boxes),
                halfExtents=[list(b[0]) for b in boxes],
                physicsClientId=cid,
            )
            positions = [list(b[1]) for b in boxes]
            orientations = [list(p.getQuaternionFromEuler((0, 0, b[2]))) for b in boxes]
            collision = p.createCollisionShapeArray(
                **kwargs, collisionFramePositions=positions, collisionFrameOrientations=orientations
            )
            visual = p.createVisualShapeArray(
                **kwargs, visualFramePositions=positions, visualFrameOrientations=orientations
            )
        return p.createMultiBody(spec.mass, collision, visual, physicsClientId=cid)

    def place(self, handle: int, position, yaw: float = 0.0) -> None:
        """Move a body so its AABB centre is at `position` (x, y on the table, or x, y, z), rotated by `yaw`."""
        p, cid = self._p, self.client
        orientation = p.getQuaternionFromEuler((0.0, 0.0, yaw))
        probe = np.array([0.0, 0.0, 1.0])
        p.resetBasePositionAndOrientation(handle, probe.tolist(), orientation, physicsClientId=cid)
        low, high = (np.asarray(v) for v in p.getAABB(handle, physicsClientId=cid))
        base_to_centre = (low + high) / 2 - probe
        if len(position) == 3:
            centre = np.asarray(position, dtype=float)
        else:  # resting on the table, half a millimetre above it
            centre = np.array([position[0], position[1], (high[2] - low[2]) / 2 + 0.0005])
        p.resetBasePositionAndOrientation(handle, (centre - base_to_centre).tolist(), orientation,
                                          physicsClientId=cid)
        p.resetBaseVelocity(handle, (0, 0, 0), (0, 0, 0), physicsClientId=cid)

    def remove(self, handle: int) -> None:
        """Remove a body from the scene."""
        self._p.removeBody(handle, physicsClientId=self.client)
        self.objects.pop(handle, None)
        if self._held is not None and self._held[0] == handle:
            self._held = None

    def clear(self) -> None:
        """Remove every object and container."""
        for handle in list(self.objects):
            self.remove(handle)

    def pose(self, handle: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion xyzw) of a body's base."""
        position, orientation = self._p.getBasePositionAndOrientation(handle, physicsClientId=self.client)
        return np.asarray(position), np.asarray(orientation)

    def set_pose(self, handle: int, position, orientation) -> None:
        """Put a body's base at `position` with quaternion `orientation` (xyzw), at rest (the inverse of `pose`)."""
        p, cid = self._p, self.client
        p.resetBasePositionAndOrientation(handle, list(position), list(orientation), physicsClientId=cid)
        p.resetBaseVelocity(handle, (0, 0, 0), (0, 0, 0), physicsClientId=cid)

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        """Save the physics state and the arm's commanded pose; put both back on exit.

        For what-if moves (e.g. the in-between gripper positions a video shows): whatever is moved,
        grasped, released or simulated inside the block is undone, so what follows it runs exactly as
        if the block had not been.
        """
        p, cid = self._p, self.client
        state = p.saveState(physicsClientId=cid)
        saved = (list(self._arm_pose), self._finger_pose, self._held)
        try:
            yield
        finally:
            p.restoreState(stateId=state, physicsClientId=cid)
            p.removeState(state, physicsClientId=cid)
            self._arm_pose, self._finger_pose, self._held = list(saved[0]), saved[1], saved[2]

    def aabb(self, handle: int) -> tuple[np.ndarray, np.ndarray]:
        """A body's world AABB (lower corner, upper corner)."""
        low, high = self._p.getAABB(handle, physicsClientId=self.client)
        return np.asarray(low), np.asarray(high)

    def local_box_corners(self, handle: int) -> np.ndarray:
        """The 8 corners (8, 3) of a body's AABB as it is posed now, relative to its base position.

        Taken while the body is upright at yaw 0, they are its bounding box in the body frame (see
        `rotation_matrix` to pose them).
        """
        low, high = self.aabb(handle)
        base = self.pose(handle)[0]
        return np.array([[b[0], c[1], d[2]] for b in (low, high) for c in (low, high) for d in (low, high)]) - base

    def rotation_matrix(self, orientation) -> np.ndarray:
        """The 3 x 3 rotation matrix of a quaternion (xyzw)."""
        return np.asarray(self._p.getMatrixFromQuaternion(orientation)).reshape(3, 3)

    def set_color(self, handle: int, color: str | None) -> None:
        """Paint a body (every link) with a named colour (None: its asset's default); renders report it."""
        spec = self.objects[handle].spec
        color = color or spec.default_color
        if color not in COLORS:
            raise ValueError(f"unknown colour {color!r}; known colours: {', '.join(COLORS)}")
        p, cid = self._p, self.client
        for link in range(-1, p.getNumJoints(handle, physicsClientId=cid)):
            p.changeVisualShape(handle, link, rgbaColor=COLORS[color], physicsClientId=cid)
        self.objects[handle] = dataclasses.replace(self.objects[handle], color=color)

    def set_static(self, handle: int, static: bool = True) -> None:
        """Make a body static (mass 0: it neither falls nor is pushed) or give it back its asset's mass."""
        mass = 0.0 if static else self.objects[handle].spec.mass
        self._p.changeDynamics(handle, -1, mass=mass, physicsClientId=self.client)

    def reset_arm(self) -> None:
        """Put the arm's joints at 0 (IK starts from the current joints: a fixed start makes moves repeatable)."""
        for joint in ARM_JOINTS:
            self._p.resetJointState(self.robot, joint, 0.0, physicsClientId=self.client)

    def centre(self, handle: int) -> np.ndarray:
        """World centre of a body's AABB."""
        low, high = self._p.getAABB(handle, physicsClientId=self.client)
        return (np.asarray(low) + np.asarray(high)) / 2

    def body_state(self, handle: int) -> rules.BodyState:
        """The `BodyState` the relation rules read."""
        p, cid = self._p, self.client
        low, high = p.getAABB(handle, physicsClientId=cid)
        position, orientation = p.getBasePositionAndOrientation(handle, physicsClientId=cid)
        yaw = p.getEulerFromQuaternion(orientation)[2]
        spec = self.objects[handle].spec
        container = None
        if spec.is_container:
            inner_x, inner_y, height = spec.dims
            container = (inner_x, inner_y, WALL_THICKNESS + height, spec.primitive == "ring")
        return rules.BodyState(tuple(low), tuple(high), tuple(position), yaw, container)

    def relations(self, subject: int, reference: int) -> set[str]:
        """The true relations between two bodies, by the geometric rule of `narrated.sim.relations`."""
        return rules.relations(
            self.body_state(subject), self.body_state(reference), self.camera.right, self.camera.forward
        )

    # ------------------------------------------------------------------------------------------ physics

    def step(self, steps: int = 1) -> None:
        """Advance physics by `steps` time steps.

        The arm is kinematic: its joints are unpowered (no motors to tune, no collisions), so after each
        step they are put back where `move_gripper` set them; a held object follows the gripper.
        """
        for _ in range(steps):
            self._p.stepSimulation(physicsClientId=self.client)
            if self._held is not None:
                self._pose_arm()
                self._follow_gripper()
        # The arm collides with nothing, so where it sagged to between steps changed nothing else.
        if self.robot is not None and self._held is None:
            self._pose_arm()

    def _pose_arm(self) -> None:
        p, cid = self._p, self.client
        for joint, value in zip(ARM_JOINTS, self._arm_pose, strict=False):
            p.resetJointState(self.robot, joint, value, physicsClientId=cid)
        for joint, sign in FINGER_JOINTS.items():
            p.resetJointState(self.robot, joint, sign * self._finger_pose, physicsClientId=cid)

    def settle(self, max_steps: int = 480, speed: float = 0.005, check_every: int = 12, on_check=None) -> int:
        """Step physics until every free body moves slower than `speed` (m/s); returns the steps taken.

        `on_check`, if given, is called after every `check_every` steps (e.g. to render a video frame).
        """
        p, cid = self._p, self.client
        for taken in range(0, max_steps, check_every):
            self.step(check_every)
            if on_check is not None:
                on_check()
            moving = False
            for handle, obj in self.objects.items():
                if obj.spec.mass > 0 and (self._held is None or handle != self._held[0]):
                    linear, angular = p.getBaseVelocity(handle, physicsClientId=cid)
                    if np.linalg.norm(linear) > speed or np.linalg.norm(angular) > 20 * speed:
                        moving = True
                        break
            if not moving:
                return taken + check_every
        return max_steps

    # ------------------------------------------------------------------------------------------ robot

    def gripper_position(self) -> np.ndarray:
        """World position between the fingertips (the point that holds an object)."""
        if self.robot is None:
            raise RuntimeError("this scene has no robot")
        state = self._p.getLinkState(self.robot, END_EFFECTOR_LINK, physicsClientId=self.client)
        return np.asarray(state[4]) - np.array([0.0, 0.0, GRIPPER_LENGTH])

    def move_gripper(self, position, iterations: int = 1) -> None:
        """Put the gripper (fingertips) at `position`, pointing down, by inverse kinematics (kinematically)."""
        if self.robot is None:
            raise RuntimeError("this scene has no robot")
        p, cid = self._p, self.client
        target = (position[0], position[1], position[2] + GRIPPER_LENGTH)
        orientation = p.getQuaternionFromEuler(DOWN)
        for _ in range(iterations):
            joints = p.calculateInverseKinematics(
                self.robot, END_EFFECTOR_LINK, target, orientation, maxNumIterations=50, physicsClientId=cid
            )
            self._arm_pose = list(joints[: len(ARM_JOINTS)])
            self._pose_arm()
        if self._held is not None:
            self._follow_gripper()

    def pose_arm_naturally(self, position=None, yaw: float = 0.0, iterations: int = 3) -> float:
        """Re-pose the arm elbow-up with the fingertips at `position` (default: where they are); returns the miss (m).

        Null-space inverse kinematics within the joint limits, started from and drawn towards
        `NATURAL_ARM_POSE`, the gripper pointing down and turned by `yaw` (rad) about the vertical (at 0 its
        fingers close along x, as `move_gripper` leaves them). The held object is not moved, and the arm
        collides with nothing, so only how the arm looks changes: for display (videos), inside `snapshot`.
        (`move_gripper`'s IK starts from the arm's current joints, which can fold the elbow down beside the
        held object and the forearm over it.) The gripper's free joints (`FREE_GRIPPER_JOINTS`) are
        straightened, so the shown arm is a function of the fingertips' position and the fingers' opening.
        """
        if self.robot is None:
            raise RuntimeError("this scene has no robot")
        p, cid = self._p, self.client
        target = np.asarray(self.gripper_position() if position is None else position, dtype=float)
        for joint in FREE_GRIPPER_JOINTS:
            p.resetJointState(self.robot, joint, 0.0, physicsClientId=cid)
        limits = [p.getJointInfo(self.robot, j, physicsClientId=cid)[8:10] for j in ARM_JOINTS]
        lower, upper = [low for low, _ in limits], [high for _, high in limits]
        self._arm_pose = list(NATURAL_ARM_POSE)
        self._pose_arm()
        for _ in range(iterations):
            joints = p.calculateInverseKinematics(
                self.robot, END_EFFECTOR_LINK, (target + [0.0, 0.0, GRIPPER_LENGTH]).tolist(),
                p.getQuaternionFromEuler((DOWN[0], DOWN[1], DOWN[2] + yaw)), lowerLimits=lower, upperLimits=upper,
                jointRanges=[high - low for low, high in limits], restPoses=list(NATURAL_ARM_POSE),
                maxNumIterations=100, physicsClientId=cid,
            )
            self._arm_pose = list(joints[: len(ARM_JOINTS)])
            self._pose_arm()
        return float(np.linalg.norm(self.gripper_position() - target))

    def open_gripper(self, is_open: bool = True) -> None:
        """Open or close the fingers (cosmetic: a held object is attached kinematically)."""
        if self.robot is None:
            return
        self._finger_pose = 0.35 if is_open else 0.05
        self._pose_arm()

    def grasp(self, handle: int) -> None:
        """Attach an object to the gripper: it follows the fingertips until `release`."""
        offset = self.centre(handle) - (self.gripper_position() if self.robot is not None else self.centre(handle))
        self._held = (handle, offset)
        self.open_gripper(False)

    def carry(self, handle: int, position) -> None:
        """Move a held object's centre to `position` (without a robot: the kinematic hand)."""
        if self.robot is not None:
            self.move_gripper(np.asarray(position) - (self._held[1] if self._held else 0.0))
        else:
            self.place(handle, tuple(position), self.yaw(handle))

    def release(self) -> None:
        """Let go of the held object (it falls under physics from where it is)."""
        if self._held is not None:
            self._p.resetBaseVelocity(self._held[0], (0, 0, 0), (0, 0, 0), physicsClientId=self.client)
        self._held = None
        self.open_gripper(True)

    @property
    def held(self) -> int | None:
        """The handle of the held object, if any."""
        return None if self._held is None else self._held[0]

    def _follow_gripper(self) -> None:
        handle, offset = self._held
        if self.robot is None:
            return
        position, orientation = self.pose(handle)
        shift = self.gripper_position() + offset - self.centre(handle)
        self._p.resetBasePositionAndOrientation(handle, (position + shift).tolist(), orientation,
                                                physicsClientId=self.client)
        self._p.resetBaseVelocity(handle, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def yaw(self, handle: int) -> float:
        """A body's rotation about +z (rad)."""
        return self._p.getEulerFromQuaternion(self.pose(handle)[1], physicsClientId=self.client)[2]

    # ------------------------------------------------------------------------------------------ camera

    def render(self, segmentation: bool = True, camera: Camera | None = None) -> View:
        """Render the scene with PyBullet's TinyRenderer (CPU, headless).

        Args:
            segmentation: also compute the segmentation mask and per-object boxes.
            camera: another camera (e.g. another image size); the scene's by default.
        """
        p = self._p
        camera = camera or self.camera
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, mask = p.getCameraImage(
            camera.width,
            camera.height,
            viewMatrix=camera.view_matrix,
            projectionMatrix=camera.projection_matrix,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            flags=flags,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[:, :, :3]
        if not segmentation:
            return View(rgb, None, {}, {})
        mask = np.asarray(mask, dtype=np.int32).reshape(camera.height, camera.width)
        boxes = boxes_from_mask(mask, list(self.objects))
        return View(rgb, mask, boxes, {h: self.objects[h].label for h in boxes})

    def close(self) -> None:
        """Disconnect this scene's physics client."""
        if self.client is not None and self._p.isConnected(physicsClientId=self.client):
            self._p.disconnect(physicsClientId=self.client)
        self.client = None

    def __enter__(self) -> TabletopScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def boxes_from_mask(mask: np.ndarray, handles: list[int]) -> dict[int, tuple[float, float, float, float]]:
    """Tight pixel boxes (x1, y1, x2, y2), x2/y2 exclusive, of each handle visible in a segmentation mask."""
    boxes = {}
    for handle in handles:
        hit = mask == handle
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size == 0:
            continue
        cols = np.flatnonzero(hit.any(axis=0))
        boxes[handle] = (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
    return boxes
