"""``narrated/PlaceObject-v0`` and ``narrated/PlaceRelation-v0``: place the held subject with four discrete moves.

The task of the paper's section 4.2. A Kuka IIWA holds the subject with its centre `HOLD_HEIGHT` = 20 cm
above the table, over the middle of the 15 x 40 cm region; the reference (for ``PlaceObject-v0`` a
container) stands in the region with a random yaw. Four actions move the gripper: 0 forward (+x, away
from the robot), 1 backward, 2 left (+y), 3 right (-y), each step t by its own distance of the
coarse-to-fine `STEP_SCHEDULE` (6.3 ... 0.6 cm forward/back, 14.5 ... 1.9 cm left/right: every region
point within 0.94 cm of one of the 1024 release points). After `EPISODE_STEPS` = 5 moves the gripper
opens, the subject falls and settles, and the episode terminates; success is the ground-truth rule
(``in`` for ``PlaceObject-v0``; the episode's relation for ``PlaceRelation-v0``, this class with
``relations=`` set). Tasks and layouts: `narrated.policy.envs.tasks`; each episode is a function of its
seed, training seeds below `TEST_SEED_START`, test seeds from it upward.

Observations (`narrated.policy.observations`): ``"object"``, the ordered object-factorized state
(subject and reference boxes in the `workspace_camera`'s 128 x 128 image, projected from their 3D
bounding boxes by default or, with ``box_source="render"``, from a segmentation render; their offset on
the table; the step one-hot; for ``PlaceRelation-v0`` the goal features); ``"rgb"``, the
`observation_camera`'s 72 x 72 image (rendered twice as large and area-averaged), the step one-hot and
the goal. Rewards come from a `narrated.policy.rewards.RewardProvider` (R_gt or R_d), shaped by the
distance to its goal position unless ``shaped=False``; a provider with a ``progress`` method (R_d+progress,
``reward="learned-dense"``) also gives the gain of its progress on every step. docs/policy.md has the
measurements behind each choice.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from narrated.goals import RELATIONS
from narrated.policy.envs.arguments import BOX_SOURCES, check_env_arguments, check_open  # noqa: F401
from narrated.policy.envs.clutter import pick_path
from narrated.policy.envs.tasks import (  # noqa: F401  (re-exported: the env's public vocabulary)
    ACTIONS,
    CONTAINERS,
    DIRECTIONS,
    EPISODE_STEPS,
    HOLD_HEIGHT,
    REGION_CENTRE,
    REGION_SIZE,
    STEP_SCHEDULE,
    SUBJECTS,
    TEST_SEED_START,
    Episode,
    Task,
    check_relations,
    release_offsets,
    sample_episode,
    sample_relation_episode,
)
from narrated.policy.observations import (  # noqa: F401  (re-exported)
    BOX_RENDER_SIZE,
    GOAL_ENCODINGS,
    OBJECT_FEATURES,
    OBS_IMAGE_SIZE,
    OFFSET_COARSE,
    OFFSET_FEATURES,
    OFFSET_FINE,
    RGB_RENDER_SIZE,
    RGB_SUPERSAMPLE,
    area_average,
    box_features,
    container_footprint_centre,
    observation_camera,
    observation_space,
    offset_features,
    project_box,
    relation_one_hot,
    workspace_camera,
)
from narrated.seeds import INSTRUCTION_STREAM

#: Physics steps between two "drop" events of `PlaceObjectEnv.frame_hook` (the settle check interval).
DROP_EVENT_STEPS = 12


class PlaceObjectEnv(gym.Env):
    """Place the held subject (see the module docstring).

    Args:
        obs_mode: "object" (object-factorized state) or "rgb" (72 x 72 image).
        split: "seen" or "unseen" assets.
        reward: "oracle" (R_gt), "learned" (R_d; needs a reward detector), "learned-dense" (R_d+progress;
            a reward detector with a progress head) or a `RewardProvider`.
        shaped: add the distance shaping to the binary reward (False: the binary-only ablation; for
            "learned-dense", its progress gains stay and no goal is synthesized).
        task: a fixed task (subject, relation, reference, colours); drawn from `split` per episode if None.
        scorer: the reward detector for ``reward="learned"``; `RewardDetector.load()` if None.
        synthesis_samples: placements analysis-by-synthesis samples per episode (learned reward).
        render_mode: None or "rgb_array" (the workspace camera at 256 x 256, for videos).
        box_source: "projected" (3D bounding boxes projected, no render) or "render" (segmentation boxes)
            for the object observation.
        shaping_scale: return per metre gained towards the goal; the provider's (R_gt 20, R_d 5) if None.
        progress_scale: return per unit of the provider's progress gained (a dense provider only); the
            provider's (`narrated.policy.rewards.PROGRESS_SCALE`) if None.
        relations: None for the "in" task (``PlaceObject-v0``); else the relations episodes are drawn
            from (``PlaceRelation-v0``: all six), the relation one-hot added to the observation.
        relation_weights: sampling weights of `relations` (None: uniform).
        goal_encoding: how the relation is told ("onehot", or "embedding": the reward detector's relation
            embedding of the episode's instruction, so paraphrases reach the policy as the BiLSTM reads them).
        embedder: what embeds instructions for ``goal_encoding="embedding"`` (`relation_embedding(sentence)`);
            the scorer, or the shipped reward detector, if None.
        instruction: the sentence to embed for every episode (e.g. the user's); None: each training episode
            is narrated afresh by the teacher's templates (`narrated.sim.narration`), seeded by the episode.

    Attributes:
        frame_hook: None, or a function the env calls with an event name, for recorders (videos):
            "reset" (layout built, subject held), "before_move" and "after_move" around each move,
            "drop" every `DROP_EVENT_STEPS` physics steps while the released subject settles, "end".
            Rendering inside it does not change the physics.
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
        relations: tuple[str, ...] | None = None,
        relation_weights: tuple[float, ...] | None = None,
        goal_encoding: str = "onehot",
        embedder=None,
        instruction: str | None = None,
        progress_scale: float | None = None,
    ) -> None:
        from narrated.policy.rewards import make_reward
        from narrated.sim import TabletopScene

        check_env_arguments(obs_mode=obs_mode, split=split, reward=reward, shaped=shaped, render_mode=render_mode,
                            synthesis_samples=synthesis_samples, box_source=box_source, shaping_scale=shaping_scale,
                            progress_scale=progress_scale, task=task, relations=relations)
        self.relations = check_relations(relations, relation_weights)
        self.relation_weights = None if relation_weights is None else tuple(float(w) for w in relation_weights)
        if goal_encoding not in GOAL_ENCODINGS:
            raise ValueError(f"goal_encoding must be one of {GOAL_ENCODINGS}, got {goal_encoding!r}")
        if goal_encoding == "embedding" and self.relations is None:
            raise ValueError("goal_encoding='embedding' tells the relation; it needs relations=")
        self.goal_encoding, self.instruction = goal_encoding, instruction
        self.embedder = None
        if goal_encoding == "embedding":
            from narrated.policy.rewards import load_detector

            self.embedder = embedder or scorer or load_detector()
            self.goal_features = len(self.embedder.relation_embedding("the cube is in the box"))
        else:
            self.goal_features = 0 if self.relations is None else len(RELATIONS)
        self.observation_space = observation_space(obs_mode, self.goal_features)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.obs_mode, self.split, self.task, self.shaped = obs_mode, split, task, shaped
        self.box_source = box_source
        self.render_mode = render_mode
        self.frame_hook: Callable[[str], None] | None = None
        self.reward_provider = make_reward(reward, scorer=scorer, samples=synthesis_samples)
        self.shaping_scale = self.reward_provider.shaping_scale if shaping_scale is None else shaping_scale
        self.progress_scale = _progress_scale(self.reward_provider, progress_scale)  # None: not a dense reward
        self._progress: float | None = None
        self.scene = TabletopScene(image_size=(BOX_RENDER_SIZE, BOX_RENDER_SIZE))
        self._box_camera = workspace_camera(BOX_RENDER_SIZE, BOX_RENDER_SIZE)
        self._rgb_camera = observation_camera(RGB_RENDER_SIZE, RGB_RENDER_SIZE)  # area-averaged to 72 x 72
        self._bodies: dict[str, int] = {}
        self._local_corners: dict[int, np.ndarray] = {}
        self.episode: Episode | None = None
        self.subject: int | None = None
        self.reference: int | None = None
        self.goal_position: np.ndarray | None = None
        self._t = 0

    @property
    def container(self) -> int | None:
        """The reference body (the "in" task's container)."""
        return self.reference

    def handle(self, key: str) -> int:
        """The body of a cluttered scene's object (its `clutter.Placed` key)."""
        return self._bodies[key]

    # --------------------------------------------------------------------------------------- gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: `seed` is its episode seed; without one, draw a training seed from `np_random`.

        With ``options`` a caller sets the scene up (a chain of goals, `narrated.policy.chain`):
        ``"objects"``, `narrated.policy.envs.clutter.Placed` objects to lay out on a cleared table (every
        one of them movable but the containers), or ``"keep": True`` to leave the table as the last
        episode left it; ``"subject"`` and ``"reference"``, the keys of two of them; ``"relation"``. The
        subject is then grasped from where it stands and carried to the hold pose (`clutter.pick_path`;
        "pick" events for recorders) instead of appearing there.
        """
        check_open(self.scene, "reset")
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, TEST_SEED_START))
        if options and "subject" in options:
            self.episode = self._scene_episode(episode_seed, options)
        elif self.relations is None:
            self.episode = sample_episode(episode_seed, self.split, self.task)
        else:
            self.episode = sample_relation_episode(episode_seed, self.split, self.relations, self.relation_weights,
                                                   self.task)
        if not (options and "subject" in options):
            self._layout(self.episode)
        self._sentence = self._instruction_of(self.episode)
        self.goal_position = None
        if self.progress_scale is None or (self.shaped and self.shaping_scale):  # a dense reward's goal only shapes
            self.goal_position = self.reward_provider.goal(self.scene, self.episode, self.subject, self.reference)
        if options and "subject" in options:
            self._pick()
        self._hold()
        self._t = 0
        self._distance = self._goal_distance()
        if self.progress_scale is not None:
            self._progress = self.reward_provider.progress(self.scene, self.episode, self.subject, self.reference)
        self._emit("reset")
        return self._get_obs(), self._get_info()

    def step(self, action):
        check_open(self.scene, "step")
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        if self._t >= EPISODE_STEPS:
            raise RuntimeError("the episode has terminated; call reset()")
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}: actions are 0-{len(ACTIONS) - 1} ({', '.join(ACTIONS)})")
        self._emit("before_move")
        self.move(int(action))
        self._t += 1
        self._emit("after_move")
        terminated = self._t == EPISODE_STEPS
        binary = 0.0
        if terminated:
            self.drop()
            success = self.reward_provider.success(self.scene, self.episode, self.subject, self.reference)
            binary = float(success)
            self._reward_success = success
        distance = self._goal_distance()
        reward = binary
        if self.shaped:
            reward += self.shaping_scale * (self._distance - distance)
        if self.progress_scale is not None:
            reward += self.progress_scale * self._progress_gain()
        self._distance = distance
        observation, info = self._get_obs(), self._get_info()
        if terminated:
            self._emit("end")
        return observation, float(reward), terminated, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.scene.render(segmentation=False, camera=workspace_camera(256, 256)).rgb

    def close(self) -> None:
        if getattr(self, "scene", None) is not None:
            self.scene.close()
            self.scene = None

    # --------------------------------------------------------------------------------------- dynamics

    def gripper_target_after(self, action: int) -> np.ndarray:
        """Where the gripper goes if `action` is the next move (world, m)."""
        step = np.asarray(STEP_SCHEDULE[self._t]) * DIRECTIONS[int(action)]
        return self._gripper_target + np.array([step[0], step[1], 0.0])

    def move(self, action: int) -> None:
        """Move the gripper (and the held subject) by step `self._t`'s distance in `action`'s direction."""
        self._gripper_target = self.gripper_target_after(action)
        self.scene.move_gripper(self._gripper_target, iterations=2)

    def drop(self) -> None:
        """Open the gripper, let the subject fall and settle (the scene keeps the arm where it released)."""
        self.scene.release()
        if self.frame_hook is None:
            self.scene.settle(max_steps=360)
        else:
            self.scene.settle(max_steps=360, check_every=DROP_EVENT_STEPS, on_check=lambda: self._emit("drop"))

    def is_success(self) -> bool:
        """The ground-truth rule: does the episode's relation hold between subject and reference?"""
        return self.episode.task.relation in self.scene.relations(self.subject, self.reference)

    def try_sequence(self, actions) -> bool:
        """Whether the moves `actions` (the rest of the episode) would end in success by the rule: a what-if.

        The moves and the drop run inside the scene's `snapshot`, so the episode is left as it was.
        """
        saved_t, saved_target = self._t, self._gripper_target.copy()
        try:
            with self.scene.snapshot():
                for action in actions:
                    self.move(int(action))
                    self._t += 1
                self.drop()
                return self.is_success()
        finally:
            self._t, self._gripper_target = saved_t, saved_target

    # --------------------------------------------------------------------------------------- helpers

    def _emit(self, event: str) -> None:
        if self.frame_hook is not None:
            self.frame_hook(event)

    def _body(self, name: str, color: str | None, key: str | None = None) -> int:
        # Each asset is loaded once per env (per `key`: a chain's scene may hold two of a kind); bodies not
        # in the episode wait far away (see `_park`).
        scene, key = self.scene, key or name
        if key not in self._bodies:
            handle = scene.add_object(name, (0.0, 0.0, -5.0 - len(self._bodies)))
            self._bodies[key] = handle
            # the 3D bounding box in the body frame (loaded upright, yaw 0), for projected boxes
            self._local_corners[handle] = scene.local_box_corners(handle)
        handle = self._bodies[key]
        scene.set_color(handle, color)  # also the label renders report
        return handle

    def _park(self) -> None:
        for index, handle in enumerate(self._bodies.values()):
            # static far away: parked bodies neither fall nor show up in renders
            self.scene.place(handle, (5.0 + index, 5.0, 0.5))
            self.scene.set_static(handle)

    def _layout(self, episode: Episode) -> None:
        self.scene.release()
        self._park()
        task = episode.task
        self.reference = self._body(task.reference, task.reference_color)
        self.subject = self._body(task.subject, task.subject_color)
        self.scene.set_static(self.subject, static=False)
        self.scene.place(self.reference, episode.reference_xy, episode.reference_yaw)

    def _scene_episode(self, seed: int, options: dict) -> Episode:
        """The episode of a scene the caller sets up (see `reset`)."""
        scene = self.scene
        if not options.get("keep"):
            scene.release()
            self._park()
            for placed in options["objects"]:
                handle = self._body(placed.name, placed.color, key=placed.key)
                scene.set_static(handle, static=scene.objects[handle].spec.is_container)
                scene.place(handle, placed.xy, placed.yaw)
            scene.settle()
        self.subject, self.reference = self._bodies[options["subject"]], self._bodies[options["reference"]]
        subject, reference = scene.objects[self.subject], scene.objects[self.reference]
        task = Task(subject.spec.name, reference.spec.name, reference.color, subject.color, options["relation"])
        return Episode(seed, task, tuple(float(v) for v in scene.centre(self.reference)[:2]), scene.yaw(self.reference))

    def _pick(self) -> None:
        """Grasp the subject where it stands and carry it above the region centre (`clutter.pick_path`)."""
        scene = self.scene
        scene.release()
        scene.reset_arm()
        path, grasp_at = pick_path(scene.gripper_position(), scene.aabb(self.subject),
                                   (REGION_CENTRE[0], REGION_CENTRE[1], HOLD_HEIGHT))
        yaw = scene.yaw(self.subject)
        for index, point in enumerate(path):
            scene.move_gripper(point, iterations=2)
            if index == grasp_at:
                scene.grasp(self.subject)
            if index > grasp_at:  # turned to the hold pose's yaw on the way, as the teacher turns what it carries
                turned = yaw * (1 - (index - grasp_at) / (len(path) - 1 - grasp_at))
                scene.place(self.subject, tuple(scene.centre(self.subject)), turned)
            self._emit("pick")
        scene.release()

    def _hold(self) -> None:
        scene = self.scene
        scene.place(self.subject, (REGION_CENTRE[0], REGION_CENTRE[1], HOLD_HEIGHT), 0.0)
        top = float(scene.aabb(self.subject)[1][2])
        self._gripper_target = np.array([REGION_CENTRE[0], REGION_CENTRE[1], top])
        scene.reset_arm()  # IK starts from the current joints: the same ones every episode, for determinism
        scene.move_gripper(self._gripper_target, iterations=3)
        scene.grasp(self.subject)

    def _progress_gain(self) -> float:
        # Not detected (None): no gain now; the next detected render gains from the last detected one.
        now = self.reward_provider.progress(self.scene, self.episode, self.subject, self.reference)
        if now is None:
            return 0.0
        before, self._progress = self._progress, now
        return 0.0 if before is None else now - before

    def _goal_distance(self) -> float:
        if self.goal_position is None:  # a dense reward without distance shaping has no goal
            return 0.0
        centre = self.scene.centre(self.subject)
        if self._t < EPISODE_STEPS:  # held: horizontal distance, the part the policy controls
            return float(np.linalg.norm(centre[:2] - self.goal_position[:2]))
        return float(np.linalg.norm(centre - self.goal_position))

    def _step_one_hot(self) -> np.ndarray:
        one_hot = np.zeros(EPISODE_STEPS + 1, dtype=np.float32)
        one_hot[self._t] = 1.0
        return one_hot

    def _instruction_of(self, episode: Episode) -> str:
        if self.goal_encoding != "embedding":
            return self.instruction or episode.task.sentence
        if self.instruction is not None:
            sentence = self.instruction
        else:
            from narrated.sim.assets import asset
            from narrated.sim.narration import narrate

            task = episode.task
            subject = asset(task.subject)
            sentence = narrate(task.relation, (subject, task.subject_color or subject.default_color),
                               (asset(task.reference), task.reference_color),
                               np.random.default_rng([episode.seed, INSTRUCTION_STREAM]))
        self._goal_vector = np.clip(self.embedder.relation_embedding(sentence), -1.0, 1.0).astype(np.float32)
        return sentence

    def _goal_features(self) -> list[np.ndarray]:
        if self.relations is None:
            return []
        if self.goal_encoding == "embedding":
            return [self._goal_vector]
        return [relation_one_hot(self.episode.task.relation)]

    def _get_obs(self):
        if self.obs_mode == "rgb":
            view = self.scene.render(segmentation=False, camera=self._rgb_camera)
            observation = {"rgb": area_average(view.rgb, RGB_SUPERSAMPLE), "step": self._step_one_hot()}
            if self.relations is not None:
                observation["goal"] = self._goal_features()[0]
            return observation
        size = (BOX_RENDER_SIZE, BOX_RENDER_SIZE)
        if self.box_source == "render":
            boxes = self.scene.render(segmentation=True, camera=self._box_camera).boxes
            features = [box_features(boxes.get(h), size) for h in (self.subject, self.reference)]
        else:
            features = [box_features(self.projected_box(h), size) for h in (self.subject, self.reference)]
        offset = offset_features(*features, self._box_camera)
        return np.concatenate([*features, offset, self._step_one_hot(), *self._goal_features()]).astype(np.float32)

    def projected_box(self, handle: int) -> tuple[float, float, float, float] | None:
        """A body's 3D bounding box, posed as the body is now, projected into the workspace camera's image."""
        position, orientation = self.scene.pose(handle)
        rotation = self.scene.rotation_matrix(orientation)
        return project_box(self._box_camera, self._local_corners[handle] @ rotation.T + np.asarray(position))

    def _get_info(self) -> dict:
        info = {
            "episode_seed": self.episode.seed,
            "sentence": self.episode.task.sentence,
            "relation": self.episode.task.relation,
            "instruction": self._sentence,
            "step": self._t,
            "goal_position": None if self.goal_position is None else self.goal_position.copy(),
        }
        if self.progress_scale is not None:
            info["reward_progress"] = self._progress
        if self._t == EPISODE_STEPS:
            info["is_success"] = self.is_success()
            info["reward_success"] = bool(self._reward_success)
        return info


def _progress_scale(provider, override: float | None) -> float | None:
    """The return per unit of progress gained of a dense provider (one with ``progress``); None for the others."""
    if not hasattr(provider, "progress"):
        if override is not None:
            raise ValueError("progress_scale needs a dense reward (reward='learned-dense')")
        return None
    return provider.progress_scale if override is None else override
