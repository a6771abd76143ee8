"""The PyBullet tabletop world: a table, a Kuka IIWA with gripper, objects, containers and a fixed camera.

Every PyBullet call passes ``physicsClientId`` so that several scenes live in one process. The robot's
methods are `narrated.sim.arm.KinematicArm`'s; rendering is `narrated.sim.render`'s (`View` and
`boxes_from_mask` are importable from here too, as are the arm's constants).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from narrated.sim import relations as rules
from narrated.sim.arm import (  # noqa: F401  (the arm's constants, importable from here as before)
    ARM_JOINTS,
    DOWN,
    END_EFFECTOR_LINK,
    FINGER_JOINTS,
    FREE_GRIPPER_JOINTS,
    GRIPPER_LENGTH,
    NATURAL_ARM_POSE,
    REST_POSITION,
    ROBOT_BASE,
    KinematicArm,
)
from narrated.sim.assets import COLORS, WALL_THICKNESS, AssetSpec, asset, wall_boxes
from narrated.sim.camera import Camera
from narrated.sim.render import View, boxes_from_mask, render_view  # noqa: F401  (View, boxes_from_mask re-exported)

TABLE_HEIGHT = 0.626  # pybullet_data's table.urdf top surface, which we put at z = 0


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


class TabletopScene(KinematicArm):
    """A tabletop world in its own PyBullet client.

    Args:
        image_size: (width, height) of renders.
        gui: open PyBullet's GUI (needs a screen) instead of DIRECT mode.
        with_robot: load the Kuka IIWA with its gripper.
        camera: the camera; default `Camera` at `image_size`.
        time_step: physics time step (s).
    """

    def __init__(
        self,
        image_size: tuple[int, int] = (128, 128),
        gui: bool = False,
        with_robot: bool = True,
        camera: Camera | None = None,
        time_step: float = 1 / 240,
    ) -> None:
        import pybullet as p
        import pybullet_data

        self._p = p
        self.client = p.connect(p.GUI if gui else p.DIRECT)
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
            self._load_robot()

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
        return render_view(self._p, self.client, camera or self.camera, self.objects, segmentation)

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


