"""``narrated/PlaceObject-v0``: put the held subject inside a container with four discrete moves.

The task of the paper's section 4.2. A Kuka IIWA holds the subject with its centre
`HOLD_HEIGHT` = 20 cm above the table, starting over the middle of the workspace region; a container
is placed uniformly in the `REGION_SIZE` = 15 x 40 cm region (x: forward/backward, y: left/right) with
a uniformly random yaw, facing up. Four actions move the gripper: 0 forward (+x, away from the robot),
1 backward (-x), 2 left (+y), 3 right (-y). After `EPISODE_STEPS` = 5 moves the gripper opens, the
subject falls, physics settles, and the episode terminates; success is the ground-truth ``in`` rule.

Step schedule (coarse to fine). With one fixed step size the 4^5 sequences cannot both span +-20 cm
and land within a centimetre of an arbitrary container centre, so step t moves by its own distance,
different along x and y (`STEP_SCHEDULE`, in metres)::

    step            1      2      3      4      5
    forward/back  6.3    4.6    3.1    1.1    0.6   cm
    left/right   14.5    9.9    5.5    3.3    1.9   cm

The schedule was found by minimising the largest distance from any point of the region to the nearest
of the 1024 release points (0.94 cm; 99th percentile 0.79 cm); the step index is part of every
observation, so the policy knows which step size its next move has. ``benchmarks/policy_oracle.py``
measures the resulting ceiling.

Objects: the subjects that fit the ~5 cm containers (`SUBJECTS`), and only the ~5 x 5 cm containers
(`CONTAINERS`: box and bowl seen, basket unseen; the 11 x 8 cm tray is left out). Each episode is a
function of its episode seed (`sample_episode`); training draws episode seeds below
`TEST_SEED_START`, evaluation uses seeds from it upward, so train and test episodes never coincide.

Observations (``obs_mode``):

* ``"object"``: the ordered object-factorized state, float32 (20,): the subject's then the container's
  box in the workspace camera's 128 x 128 image (centre x, centre y, width, height, all / image size,
  and a visible flag), the container-minus-subject offset on the table read from the two boxes and the
  camera calibration (`offset_features`: coarse x, y and fine x, y), then a one-hot
  of the step index (T + 1 entries). The boxes come from a perfect detector: by default
  (``box_source="projected"``) the projection of each object's 3D bounding box (oriented with the
  body), computed without rendering -- amodal, sub-pixel, ~8x cheaper than an episode's renders;
  ``box_source="render"`` takes the tight boxes of the segmentation mask of a 128 x 128 render.
* ``"rgb"``: a dict with ``"rgb"``, the 72 x 72 x 3 uint8 image, and ``"step"``, the same one-hot.
  The image is the `observation_camera`'s view, rendered at `RGB_SUPERSAMPLE` times the size and
  area-averaged (as a camera's pixels integrate light), so an edge between pixels shows as a blended
  colour instead of jumping a whole pixel.

The boxes use the `workspace_camera`, which sees the held subject anywhere it can go (the scene's
default camera, which the reward detector is trained on, cuts it off at 20 cm height). The RGB
observation's camera is higher and narrower: ~1.2 px per cm on the table across and in depth, where the
workspace camera's 72 x 72 view gives 0.94 across and 0.62 in depth, while the task needs releases
within ~2.5 cm. The learned reward scores the final render of the default camera.

Rewards come from a `narrated.policy.rewards.RewardProvider` (oracle R_gt or learned R_d), shaped by the
distance to its goal position unless ``shaped=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from narrated.goals import Goal

EPISODE_STEPS = 5
HOLD_HEIGHT = 0.20
REGION_CENTRE = (0.0, 0.0)
REGION_SIZE = (0.15, 0.40)
#: (forward/backward, left/right) move of each step, metres.
STEP_SCHEDULE: tuple[tuple[float, float], ...] = (
    (0.063, 0.145),
    (0.046, 0.099),
    (0.031, 0.055),
    (0.011, 0.033),
    (0.006, 0.019),
)
ACTIONS = ("forward", "backward", "left", "right")
#: Unit direction (x, y) of each action.
DIRECTIONS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
SUBJECTS = {"seen": ("cube", "ball", "orange", "lego", "mug", "duck"), "unseen": ("can", "domino", "teddy")}
CONTAINERS = {"seen": ("box", "bowl"), "unseen": ("basket",)}
TEST_SEED_START = 1_000_000_000
OBS_IMAGE_SIZE = 72
#: The RGB observation is rendered at this multiple of `OBS_IMAGE_SIZE` and area-averaged (1: no anti-aliasing).
RGB_SUPERSAMPLE = 2
RGB_RENDER_SIZE = OBS_IMAGE_SIZE * RGB_SUPERSAMPLE
BOX_RENDER_SIZE = 128
#: Scales (m) of the coarse and fine container-minus-subject offset features (`offset_features`).
OFFSET_COARSE, OFFSET_FINE = 0.4, 0.05
OFFSET_FEATURES = 4
OBJECT_FEATURES = 2 * 5 + OFFSET_FEATURES + EPISODE_STEPS + 1
BOX_SOURCES = ("projected", "render")


def workspace_camera(width: int, height: int):
    """The observation camera: behind the default one, higher, looking at the workspace (sees 0-23 cm up)."""
    from narrated.sim.camera import Camera

    return Camera(width, height, eye=(0.7, 0.0, 0.6), target=(0.0, 0.0, 0.08), fov=45.0)


def observation_camera(width: int, height: int):
    """The RGB observation's camera: higher and narrower than the workspace camera, the region filling the view.

    Chosen by a grid search for the most pixels per cm (~1.2 on the table, ~1.4 at the hold height)
    with the region plus container margins seen at the table and the hold height, from the robot's
    opposite side so the held subject stays in front of the arm.
    """
    from narrated.sim.camera import Camera

    return Camera(width, height, eye=(0.55, 0.0, 1.15), target=(-0.1, 0.0, 0.1), fov=26.0)


def area_average(rgb: np.ndarray, factor: int) -> np.ndarray:
    """A uint8 (H, W, 3) image shrunk `factor` times in each direction by averaging each factor x factor block."""
    if factor == 1:
        return rgb
    height, width = rgb.shape[0] // factor, rgb.shape[1] // factor
    blocks = rgb.astype(np.float32).reshape(height, factor, width, factor, 3)
    return np.rint(blocks.mean(axis=(1, 3))).astype(np.uint8)


@dataclass(frozen=True)
class Task:
    """What to put where, without the layout: the instruction's nouns resolved to catalogue assets.

    Attributes:
        subject: catalogue name of the object to place.
        container: catalogue name of the container.
        container_color: colour of the container (named in the sentence).
        subject_color: colour of the subject (None: the asset's default).
    """

    subject: str
    container: str
    container_color: str
    subject_color: str | None = None

    @property
    def goal(self) -> Goal:
        return Goal(self.subject, "in", f"{self.container_color} {self.container}")

    @property
    def sentence(self) -> str:
        return f"put the {self.subject} inside the {self.container_color} {self.container}"


@dataclass(frozen=True)
class Episode:
    """One episode's layout, a pure function of its seed (see `sample_episode`).

    Attributes:
        seed: the episode seed.
        task: subject, container and colours.
        container_xy: container centre on the table (m).
        container_yaw: container yaw (rad).
    """

    seed: int
    task: Task
    container_xy: tuple[float, float]
    container_yaw: float


def sample_episode(seed: int, split: str = "seen", task: Task | None = None) -> Episode:
    """The episode of a seed: the task (unless given) from `split`'s assets, then the container's pose."""
    from narrated.sim.assets import COLORS

    if split not in SUBJECTS:
        raise ValueError(f"split must be 'seen' or 'unseen', got {split!r}")
    rng = np.random.default_rng(seed)
    colors = sorted(COLORS)
    drawn = Task(
        subject=str(rng.choice(SUBJECTS[split])),
        container=str(rng.choice(CONTAINERS[split])),
        container_color=str(rng.choice(colors)),
    )
    offset = (rng.uniform(-0.5, 0.5, size=2) * np.asarray(REGION_SIZE)).tolist()
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    xy = (REGION_CENTRE[0] + offset[0], REGION_CENTRE[1] + offset[1])
    return Episode(seed, task or drawn, xy, yaw)


def release_offsets(actions: np.ndarray) -> np.ndarray:
    """Gripper displacement (x, y) after each action sequence of `actions` (N, T) -> (N, 2), in metres."""
    actions = np.asarray(actions)
    schedule = np.asarray(STEP_SCHEDULE)[: actions.shape[-1]]
    return (DIRECTIONS[actions] * schedule[None]).sum(axis=1)


def observation_space(obs_mode: str) -> spaces.Space:
    """The observation space of an observation mode ("object" or "rgb")."""
    step = spaces.Box(0.0, 1.0, shape=(EPISODE_STEPS + 1,), dtype=np.float32)
    if obs_mode == "object":
        low = np.zeros(OBJECT_FEATURES, dtype=np.float32)
        low[10 : 10 + OFFSET_FEATURES] = -1.0
        return spaces.Box(low, np.ones(OBJECT_FEATURES, dtype=np.float32), dtype=np.float32)
    if obs_mode == "rgb":
        image = spaces.Box(0, 255, shape=(OBS_IMAGE_SIZE, OBS_IMAGE_SIZE, 3), dtype=np.uint8)
        return spaces.Dict({"rgb": image, "step": step})
    raise ValueError(f"obs_mode must be 'object' or 'rgb', got {obs_mode!r}")


def offset_features(subject: np.ndarray, container: np.ndarray, camera) -> np.ndarray:
    """The container-minus-subject offset on the table (x, y), coarse (/ `OFFSET_COARSE`) and fine (/ `OFFSET_FINE`).

    Read from the two box features and the camera's calibration: the subject's box centre is cast onto
    the plane of the hold height (the robot knows where it holds); the container's footprint centre is
    estimated from its box without knowing its height (`container_footprint_centre`). In the image the
    held subject is seen ~20 cm above the container, a parallax of ~0.2 of the image that changes across
    the workspace, so the raw box centres hide the centimetre offsets the last moves need. Zeros unless
    both boxes are visible; fine offsets clipped to +-1.
    """
    if not (subject[4] and container[4]):
        return np.zeros(4, dtype=np.float32)
    size = np.array([camera.width, camera.height])
    held = _plane_point(camera, subject[:2] * size, HOLD_HEIGHT)[:2]
    target = container_footprint_centre(container, camera)
    offset = target - held
    return np.concatenate([offset / OFFSET_COARSE, np.clip(offset / OFFSET_FINE, -1.0, 1.0)]).astype(np.float32)


def container_footprint_centre(container: np.ndarray, camera) -> np.ndarray:
    """Where on the table (x, y) the centre of a container standing on it is, from its box features alone.

    The box's bottom edge is the container's nearest point on the table (the camera looks down at it),
    so casting the bottom-centre pixel onto z = 0 gives a point of its footprint's near side, wherever
    its walls end; the footprint centre lies half its extent farther along the horizontal viewing
    direction, with the extent read from the box's width cast at the same row (square and round
    footprints extend as far in depth as across, at any yaw). No height is assumed: casting the box
    centre onto one fixed plane at 1.8 cm (the previous feature) was off by ~1 cm for a
    container taller than the training ones (the 5 cm basket; 0.5 cm for the 2.5 cm bowl).
    """
    size = np.array([camera.width, camera.height])
    (cx, cy), (w, h) = container[:2] * size, container[2:4] * size
    bottom = cy + h / 2
    near = _plane_point(camera, (cx, bottom), 0.0)[:2]
    left, right = (_plane_point(camera, (cx + side * w / 2, bottom), 0.0)[:2] for side in (-1, 1))
    view = near - np.asarray(camera.eye, float)[:2]
    return near + view / np.linalg.norm(view) * np.linalg.norm(right - left) / 2


def _plane_point(camera, pixel, height: float) -> np.ndarray:
    origin, direction = camera.pixel_to_ray(pixel)
    return origin + direction * ((height - origin[2]) / direction[2])


def project_box(camera, corners: np.ndarray) -> tuple[float, float, float, float] | None:
    """The pixel box (x1, y1, x2, y2) of world points (N, 3) seen by `camera`, clipped; None if outside."""
    pixels = camera.world_to_pixel(corners)
    x1, y1 = np.clip(pixels.min(axis=0), 0.0, (camera.width, camera.height))
    x2, y2 = np.clip(pixels.max(axis=0), 0.0, (camera.width, camera.height))
    if x2 - x1 <= 0.0 or y2 - y1 <= 0.0:
        return None
    return float(x1), float(y1), float(x2), float(y2)


def box_features(box: tuple[float, float, float, float] | None, image_size: tuple[int, int]) -> np.ndarray:
    """(centre x, centre y, width, height) / image size and a visible flag; zeros when not visible."""
    if box is None:
        return np.zeros(5, dtype=np.float32)
    width, height = image_size
    x1, y1, x2, y2 = box
    return np.array([(x1 + x2) / 2 / width, (y1 + y2) / 2 / height, (x2 - x1) / width, (y2 - y1) / height, 1.0],
                    dtype=np.float32)


class PlaceObjectEnv(gym.Env):
    """Put the held subject inside the container (see the module docstring).

    Args:
        obs_mode: "object" (object-factorized state) or "rgb" (72 x 72 image).
        split: "seen" or "unseen" assets.
        reward: "oracle" (R_gt), "learned" (R_d; needs a reward detector) or a `RewardProvider`.
        shaped: add the distance shaping to the binary reward (False: the binary-only ablation).
        task: a fixed task (subject, container, colours); drawn from `split` per episode if None.
        scorer: the reward detector for ``reward="learned"``; `RewardDetector.load()` if None.
        synthesis_samples: placements analysis-by-synthesis samples per episode (learned reward).
        render_mode: None or "rgb_array" (the workspace camera at 256 x 256, for videos).
        box_source: "projected" (3D bounding boxes projected, no render) or "render" (segmentation boxes)
            for the object observation.
        shaping_scale: return per metre gained towards the goal; the provider's (R_gt 20, R_d 5) if None.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        obs_mode: str = "object",
        split: str = "seen",
        reward="oracle",
        shaped: bool = True,
        task: Task | None = None,
        scorer=None,
        synthesis_samples: int = 32,
        render_mode: str | None = None,
        box_source: str = "projected",
        shaping_scale: float | None = None,
    ) -> None:
        from narrated.policy.rewards import make_reward
        from narrated.sim import TabletopScene

        self.observation_space = observation_space(obs_mode)
        self.action_space = spaces.Discrete(len(ACTIONS))
        if split not in SUBJECTS:
            raise ValueError(f"split must be 'seen' or 'unseen', got {split!r}")
        if box_source not in BOX_SOURCES:
            raise ValueError(f"box_source must be one of {BOX_SOURCES}, got {box_source!r}")
        self.obs_mode, self.split, self.task, self.shaped = obs_mode, split, task, shaped
        self.box_source = box_source
        self._local_corners: dict[int, np.ndarray] = {}
        self.render_mode = render_mode
        self.reward_provider = make_reward(reward, scorer=scorer, samples=synthesis_samples)
        self.shaping_scale = self.reward_provider.shaping_scale if shaping_scale is None else shaping_scale
        self.scene = TabletopScene(image_size=(BOX_RENDER_SIZE, BOX_RENDER_SIZE))
        self._box_camera = workspace_camera(BOX_RENDER_SIZE, BOX_RENDER_SIZE)
        self._rgb_camera = observation_camera(RGB_RENDER_SIZE, RGB_RENDER_SIZE)  # area-averaged to 72 x 72
        self._bodies: dict[str, int] = {}
        self.episode: Episode | None = None
        self.subject: int | None = None
        self.container: int | None = None
        self.goal_position: np.ndarray | None = None
        self._t = 0
        self._last_view = None

    # --------------------------------------------------------------------------------------- gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: `seed` is its episode seed; without one, draw a training seed from `np_random`."""
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, TEST_SEED_START))
        self.episode = sample_episode(episode_seed, self.split, self.task)
        self._layout(self.episode)
        self.goal_position = self.reward_provider.goal(self.scene, self.episode, self.subject, self.container)
        self._hold()
        self._t = 0
        self._distance = self._goal_distance()
        return self._get_obs(), self._get_info()

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        if self._t >= EPISODE_STEPS:
            raise RuntimeError("the episode has terminated; call reset()")
        self.move(int(action))
        self._t += 1
        terminated = self._t == EPISODE_STEPS
        binary = 0.0
        if terminated:
            self.drop()
            success = self.reward_provider.success(self.scene, self.episode, self.subject, self.container)
            binary = float(success)
            self._reward_success = success
        distance = self._goal_distance()
        reward = binary
        if self.shaped:
            reward += self.shaping_scale * (self._distance - distance)
        self._distance = distance
        return self._get_obs(), float(reward), terminated, False, self._get_info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.scene.render(segmentation=False, camera=workspace_camera(256, 256)).rgb

    def close(self) -> None:
        if getattr(self, "scene", None) is not None:
            self.scene.close()
            self.scene = None

    # --------------------------------------------------------------------------------------- dynamics

    def move(self, action: int) -> None:
        """Move the gripper (and the held subject) by step `self._t`'s distance in `action`'s direction."""
        step = np.asarray(STEP_SCHEDULE[self._t]) * DIRECTIONS[action]
        target = self._gripper_target + np.array([step[0], step[1], 0.0])
        self._gripper_target = target
        self.scene.move_gripper(target, iterations=2)

    def drop(self) -> None:
        """Open the gripper, let the subject fall and settle (the scene keeps the arm where it released)."""
        self.scene.release()
        self.scene.settle(max_steps=360)

    def is_success(self) -> bool:
        """The ground-truth rule: is the subject in the container?"""
        return "in" in self.scene.relations(self.subject, self.container)

    # --------------------------------------------------------------------------------------- helpers

    def _body(self, name: str, color: str | None) -> int:
        # Each asset is loaded once per env; bodies not in the episode wait far below the table.
        from narrated.sim.assets import COLORS, asset
        from narrated.sim.scene import SceneObject

        scene = self.scene
        if name not in self._bodies:
            self._bodies[name] = scene.add_object(name, (0.0, 0.0, -5.0 - len(self._bodies)))
            # the 3D bounding box in the body frame (loaded upright, yaw 0), for projected boxes
            handle = self._bodies[name]
            low, high = (np.asarray(v) for v in scene._p.getAABB(handle, physicsClientId=scene.client))
            base = np.asarray(scene._p.getBasePositionAndOrientation(handle, physicsClientId=scene.client)[0])
            bounds = (low, high)
            self._local_corners[handle] = np.array(
                [[bounds[i][0], bounds[j][1], bounds[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
            ) - base
        handle = self._bodies[name]
        color = color or asset(name).default_color
        p = scene._p
        for link in range(-1, p.getNumJoints(handle, physicsClientId=scene.client)):
            p.changeVisualShape(handle, link, rgbaColor=COLORS[color], physicsClientId=scene.client)
        scene.objects[handle] = SceneObject(handle, asset(name), color)  # the label renders report
        return handle

    def _park(self) -> None:
        p, cid = self.scene._p, self.scene.client
        for index, handle in enumerate(self._bodies.values()):
            # static far away: parked bodies neither fall nor show up in renders
            self.scene.place(handle, (5.0 + index, 5.0, 0.5))
            p.changeDynamics(handle, -1, mass=0.0, physicsClientId=cid)

    def _layout(self, episode: Episode) -> None:
        from narrated.sim.assets import asset

        self.scene.release()
        self._park()
        task = episode.task
        self.container = self._body(task.container, task.container_color)
        self.subject = self._body(task.subject, task.subject_color)
        p, cid = self.scene._p, self.scene.client
        p.changeDynamics(self.subject, -1, mass=asset(task.subject).mass, physicsClientId=cid)
        self.scene.place(self.container, episode.container_xy, episode.container_yaw)

    def _hold(self) -> None:
        from narrated.sim.scene import ARM_JOINTS

        scene = self.scene
        scene.place(self.subject, (REGION_CENTRE[0], REGION_CENTRE[1], HOLD_HEIGHT), 0.0)
        low, high = scene._p.getAABB(self.subject, physicsClientId=scene.client)
        top = float(high[2])
        self._gripper_target = np.array([REGION_CENTRE[0], REGION_CENTRE[1], top])
        # IK starts from the current joints: start every episode from the same ones, for determinism
        for joint in ARM_JOINTS:
            scene._p.resetJointState(scene.robot, joint, 0.0, physicsClientId=scene.client)
        scene.move_gripper(self._gripper_target, iterations=3)
        scene.grasp(self.subject)

    def _goal_distance(self) -> float:
        centre = self.scene.centre(self.subject)
        if self._t < EPISODE_STEPS:  # held: horizontal distance, the part the policy controls
            return float(np.linalg.norm(centre[:2] - self.goal_position[:2]))
        return float(np.linalg.norm(centre - self.goal_position))

    def _step_one_hot(self) -> np.ndarray:
        one_hot = np.zeros(EPISODE_STEPS + 1, dtype=np.float32)
        one_hot[self._t] = 1.0
        return one_hot

    def _get_obs(self):
        if self.obs_mode == "rgb":
            view = self.scene.render(segmentation=False, camera=self._rgb_camera)
            return {"rgb": area_average(view.rgb, RGB_SUPERSAMPLE), "step": self._step_one_hot()}
        size = (BOX_RENDER_SIZE, BOX_RENDER_SIZE)
        if self.box_source == "render":
            boxes = self.scene.render(segmentation=True, camera=self._box_camera).boxes
            features = [box_features(boxes.get(h), size) for h in (self.subject, self.container)]
        else:
            features = [box_features(self.projected_box(h), size) for h in (self.subject, self.container)]
        offset = offset_features(*features, self._box_camera)
        return np.concatenate([*features, offset, self._step_one_hot()]).astype(np.float32)

    def projected_box(self, handle: int) -> tuple[float, float, float, float] | None:
        """A body's 3D bounding box, posed as the body is now, projected into the workspace camera's image."""
        p, cid = self.scene._p, self.scene.client
        position, orientation = p.getBasePositionAndOrientation(handle, physicsClientId=cid)
        rotation = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        return project_box(self._box_camera, self._local_corners[handle] @ rotation.T + np.asarray(position))

    def _get_info(self) -> dict:
        info = {
            "episode_seed": self.episode.seed,
            "sentence": self.episode.task.sentence,
            "step": self._t,
            "goal_position": self.goal_position.copy(),
        }
        if self._t == EPISODE_STEPS:
            info["is_success"] = self.is_success()
            info["reward_success"] = bool(self._reward_success)
        return info
