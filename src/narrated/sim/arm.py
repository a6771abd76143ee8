"""The Kuka IIWA with its gripper, moved kinematically: `KinematicArm`, the robot half of `TabletopScene`.

The arm's joints are unpowered and collide with nothing; each move puts them where inverse kinematics
says, and a grasped object is attached to the fingertips until it is released.
"""

from __future__ import annotations

import math

import numpy as np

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
#: The links of the two fingertips.
FINGERTIP_LINKS = (10, 13)


class KinematicArm:
    """The robot methods of `narrated.sim.scene.TabletopScene` (a mixin: it uses the scene's PyBullet
    module ``_p``, its ``client``, ``robot`` handle, and its ``pose`` / ``centre`` / ``place`` / ``yaw``).

    State: ``_arm_pose`` (the commanded joint angles), ``_finger_pose`` (finger opening, rad) and
    ``_held`` (the grasped handle and its offset from the fingertips, or None).
    """

    robot: int | None

    def _load_robot(self) -> None:
        """Load the Kuka IIWA with its gripper, unpowered and colliding with nothing, at rest and open."""
        p, cid = self._p, self.client
        self.robot = p.loadSDF("kuka_iiwa/kuka_with_gripper2.sdf", physicsClientId=cid)[0]
        p.resetBasePositionAndOrientation(self.robot, ROBOT_BASE, (0, 0, 0, 1), physicsClientId=cid)
        for joint in range(p.getNumJoints(self.robot, physicsClientId=cid)):
            p.setCollisionFilterGroupMask(self.robot, joint, 0, 0, physicsClientId=cid)
            p.setJointMotorControl2(self.robot, joint, p.VELOCITY_CONTROL, force=0, physicsClientId=cid)
        p.setCollisionFilterGroupMask(self.robot, -1, 0, 0, physicsClientId=cid)
        self.move_gripper(REST_POSITION)
        self.open_gripper(True)

    def reset_arm(self) -> None:
        """Put the arm's joints at 0 (IK starts from the current joints: a fixed start makes moves repeatable)."""
        for joint in ARM_JOINTS:
            self._p.resetJointState(self.robot, joint, 0.0, physicsClientId=self.client)

    def _pose_arm(self) -> None:
        p, cid = self._p, self.client
        for joint, value in zip(ARM_JOINTS, self._arm_pose, strict=False):
            p.resetJointState(self.robot, joint, value, physicsClientId=cid)
        for joint, sign in FINGER_JOINTS.items():
            p.resetJointState(self.robot, joint, sign * self._finger_pose, physicsClientId=cid)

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

    def fingertip_gap(self) -> float:
        """The horizontal gap (m) between the inner faces of the two fingertips' bounding boxes, as posed now."""
        p, cid = self._p, self.client
        tips = [p.getAABB(self.robot, link, physicsClientId=cid) for link in FINGERTIP_LINKS]
        (low_a, high_a), (low_b, high_b) = (tuple(np.asarray(v) for v in tip) for tip in tips)
        centre_a, centre_b = (low_a + high_a) / 2, (low_b + high_b) / 2
        axis = int(np.argmax(np.abs(centre_a - centre_b)[:2]))  # the axis the fingers close along
        if centre_a[axis] > centre_b[axis]:
            return float(low_a[axis] - high_b[axis])
        return float(low_b[axis] - high_a[axis])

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
