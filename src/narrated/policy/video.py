"""Rollout videos worth watching: a camera that sees gripper, subject and reference, the arm's path
interpolated between the env's moves, the fall after the release, and the instruction and outcome on
the frames.

`record_rollout` runs a policy on one `PlaceObjectEnv` episode and renders, through the env's
``frame_hook``: the start; `frames_per_move` frames per move (the in-between gripper positions are
rendered inside a `TabletopScene.snapshot`, then the env makes its own move); the first `SLOW_FALL_STEPS`
physics steps after the release every `SLOW_FALL_EVERY` steps (4x slow motion, a what-if fall inside a
snapshot, identical to the env's: physics is deterministic from a restored state), the rest of the fall
every ``DROP_EVENT_STEPS`` steps as the env simulates it; and the end. Nothing the recorder does changes
the episode: the same seed and actions end with the subject at the same position to the bit.
`annotate` puts each frame between two bands, the instruction in the upper one and the move ("move 2/5:
left") in the lower one, holds the first frame `HOLD_START` s and ends with the outcome by the
ground-truth rule (and the reward detector's verdict, if given) held `HOLD_END` s; `write_video` writes
an H.264 mp4 atomically; `save_rollout_video` does both. About 4-5 s at `FPS`, 640 x 440.

The arm is shown re-posed (`TabletopScene.pose_arm_naturally`: elbow up, the gripper turned
`DISPLAY_YAW` so its fingers close across the view), at the fingertips' true position; the arm is
kinematic and collides with nothing, so its joint angles change nothing in the episode, but the env's
own IK folds the elbow down beside the held subject and the front finger covers it. ``display_arm=False``
shows the env's joints.

The camera (`viewing_camera`): eye `VIEW_EYE` looking at `VIEW_TARGET`, on the default camera's side
(+x, facing the robot) 0.8 m away and 25 degrees above the horizontal, its field of view fitted so the
workspace region plus margins, from the table to the gripper (`view_extent`), fills the 16:9 frame. Chosen by
``benchmarks/video_camera_search.py``: the most visible pixels of subject plus reference, with the arm
present, over rollouts of all six relations, among the eyes within 15 degrees of the default camera's
direction (so "left of" is image left and "behind" image up, as the sentence says), at least 25 degrees
up (so forward and backward moves show) and leaving on average at least 3/4 of the held subject in view.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: (width, height) of the rendered view; the video adds `BAND` pixels above and below.
VIDEO_SIZE = (640, 360)
FPS = 20
BAND = 40
#: Chosen by benchmarks/video_camera_search.py (see the module docstring).
VIEW_EYE = (0.725, 0.0, 0.488)
VIEW_TARGET = (0.0, 0.0, 0.15)
#: What the view must frame: the region plus these margins (x, y; m), from the table up to this height (m).
VIEW_MARGIN = (0.06, 0.06)
VIEW_TOP = 0.36
#: The displayed gripper is turned by this (rad) about the vertical, so its fingers close along y (see `_Recorder`).
DISPLAY_YAW = np.pi / 2
#: The first physics steps (1/240 s) after the release, shown every `SLOW_FALL_EVERY` steps (4x slow motion at 20 fps).
SLOW_FALL_STEPS, SLOW_FALL_EVERY = 48, 3
#: How the captions name the env's actions: they are the robot's directions, the camera faces the robot.
MOVE_WORDS = {"forward": "forward, away from the robot", "backward": "back, towards the robot",
              "left": "to the robot's left", "right": "to the robot's right"}
#: Seconds the first frame and the last (with the outcome) are held.
HOLD_START, HOLD_END = 0.5, 1.0
BACKGROUND = (32, 32, 32)
TEXT = (240, 240, 240)
SUCCESS_COLOUR, FAILURE_COLOUR = (90, 220, 110), (240, 90, 80)


def view_extent() -> np.ndarray:
    """The world points (8, 3) the viewing camera frames: the region's corners plus margins, at 0 and `VIEW_TOP`."""
    from narrated.policy.envs.place import REGION_CENTRE, REGION_SIZE

    half = np.asarray(REGION_SIZE) / 2 + np.asarray(VIEW_MARGIN)
    return np.array([[REGION_CENTRE[0] + sx * half[0], REGION_CENTRE[1] + sy * half[1], z]
                     for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, VIEW_TOP)])


def viewing_camera(width: int = VIDEO_SIZE[0], height: int = VIDEO_SIZE[1], eye=VIEW_EYE, target=VIEW_TARGET):
    """The video camera: at `eye` looking at `target`, its field of view fitted to `view_extent`."""
    from narrated.sim.camera import Camera, fit_fov

    fov = fit_fov(eye, target, view_extent(), width / height)
    return Camera(width, height, eye=tuple(eye), target=tuple(target), fov=fov)


@dataclass
class Rollout:
    """One recorded episode.

    Attributes:
        frames: the renders (H, W, 3) uint8, in order, without text.
        captions: what happens in each frame ("start", "move 2/5: left", "released").
        sentence: the instruction.
        actions: the policy's actions.
        success: the ground-truth rule's verdict at the end.
        info: the env's final info.
    """

    frames: list[np.ndarray]
    captions: list[str]
    sentence: str
    actions: list[int] = field(default_factory=list)
    success: bool = False
    info: dict = field(default_factory=dict)


class _Recorder:
    """The env's ``frame_hook``: renders the events of an episode, interpolating each move."""

    def __init__(self, env, camera, frames_per_move: int, render: bool, display_arm: bool, slow_fall: bool) -> None:
        self.env, self.camera, self.frames_per_move, self.render = env, camera, frames_per_move, render
        self.display_arm, self.slow_fall = display_arm, slow_fall
        self.frames: list[np.ndarray] = []
        self.captions: list[str] = []
        self.events: list[str] = []
        self.action: int | None = None
        self.caption = ""
        self.moves = 0
        self.fall_steps = 0

    def __call__(self, event: str) -> None:
        from narrated.policy.envs.place import ACTIONS, DROP_EVENT_STEPS, EPISODE_STEPS

        self.events.append(event)
        if not self.render:
            return
        if event == "pick":  # a cluttered scene's subject picked up where it stands (`narrated.policy.envs.clutter`)
            task = self.env.episode.task
            self._frame(" ".join(["picking up the", *([task.subject_color] if task.subject_color else []),
                                  task.subject]))
        elif event == "reset":
            self._frame("start")
        elif event == "before_move":
            self.moves += 1
            self.caption = f"move {self.moves}/{EPISODE_STEPS}: {MOVE_WORDS[ACTIONS[self.action]]}"
            self._interpolate()
        elif event == "after_move":
            self._frame(self.caption)
            if self.moves == EPISODE_STEPS and self.slow_fall:
                self._fall_slowly()
        elif event == "drop":
            self.fall_steps += DROP_EVENT_STEPS
            if not self.slow_fall or self.fall_steps > SLOW_FALL_STEPS:  # the slow fall showed those
                self._frame("released")
        elif event == "end":
            self._frame("released")

    def _frame(self, caption: str) -> None:
        scene = self.env.scene
        if self.display_arm:  # the arm shown elbow-up, fingers across the view (see the module docstring)
            with scene.snapshot():
                scene.pose_arm_naturally(yaw=DISPLAY_YAW)
                rgb = scene.render(segmentation=False, camera=self.camera).rgb
        else:
            rgb = scene.render(segmentation=False, camera=self.camera).rgb
        self.frames.append(rgb)
        self.captions.append(caption)

    def _interpolate(self) -> None:
        """Render the in-between gripper positions of the coming move, then put the scene back as it was."""
        if self.frames_per_move == 1:
            return
        scene = self.env.scene
        start = scene.gripper_position()
        target = np.asarray(self.env.gripper_target_after(self.action), dtype=float)
        with scene.snapshot():
            for k in range(1, self.frames_per_move):
                scene.move_gripper(start + (target - start) * k / self.frames_per_move, iterations=2)
                self._frame(self.caption)

    def _fall_slowly(self) -> None:
        """Render the first `SLOW_FALL_STEPS` physics steps after the release every `SLOW_FALL_EVERY` steps.

        A what-if inside a snapshot: release and step exactly as the env's drop does (physics is
        deterministic from a restored state, so this is the fall the env then simulates), then put the
        scene back for the env's own drop.
        """
        scene = self.env.scene
        with scene.snapshot():
            scene.release()
            for _ in range(SLOW_FALL_STEPS // SLOW_FALL_EVERY):
                scene.step(SLOW_FALL_EVERY)
                self._frame("released (slow motion)")


def record_rollout(env, act: Callable[[object], int], seed: int, camera=None, frames_per_move: int = 8,
                   render: bool = True, display_arm: bool = True, slow_fall: bool = True,
                   options: dict | None = None) -> Rollout:
    """Run the policy `act` for one episode of `env` (reset with `seed`), rendering it for a video.

    Args:
        env: a `PlaceObjectEnv` (or a wrapper of one) whose steps call ``env.frame_hook``.
        act: the policy, observation -> action.
        seed: the episode seed passed to ``env.reset``.
        camera: the camera of the frames; `viewing_camera()` if None.
        frames_per_move: frames per move, the last one the env's real move (>= 1).
        render: False runs the episode without rendering (the same outcome, no frames).
        display_arm: show the arm elbow-up with the fingers across the view (`TabletopScene.pose_arm_naturally`,
            for display only); False shows the joints the env's IK left.
        slow_fall: show the first `SLOW_FALL_STEPS` physics steps after the release every `SLOW_FALL_EVERY`
            steps (slow motion; a fall of 20 cm lasts 0.2 s), the rest every ``DROP_EVENT_STEPS``.
        options: ``env.reset``'s options (a cluttered scene's, `narrated.policy.chain`).

    Returns:
        The `Rollout`; the env is left at the episode's end (e.g. for the reward detector's render).
    """
    if frames_per_move < 1:
        raise ValueError(f"frames_per_move must be at least 1, got {frames_per_move}")
    base = getattr(env, "unwrapped", env)
    recorder = _Recorder(base, camera or viewing_camera(), frames_per_move, render, display_arm, slow_fall)
    base.frame_hook = recorder
    try:
        observation, info = env.reset(seed=seed, options=options)
        if "reset" not in recorder.events:
            raise RuntimeError(f"{type(base).__name__} does not call frame_hook; it cannot be recorded")
        actions, terminated = [], False
        while not terminated:
            recorder.action = int(act(observation))
            actions.append(recorder.action)
            observation, _, terminated, truncated, info = env.step(recorder.action)
            terminated = terminated or truncated
    finally:
        base.frame_hook = None
    return Rollout(recorder.frames, recorder.captions, info.get("sentence", ""), actions,
                   bool(info.get("is_success", False)), dict(info))


def outcome_line(success: bool, detector=None) -> str:
    """The outcome caption: the rule's verdict, then the reward detector's (bool, or a note such as "unavailable")."""
    line = "success" if success else "failed"
    if isinstance(detector, bool):
        line += f"  ·  reward detector: {'goal reached' if detector else 'not reached'}"
    elif detector is not None:
        line += f"  ·  reward detector: {detector}"
    return line


def compose(frame: np.ndarray, top: str = "", bottom: str = "", bottom_colour=TEXT) -> np.ndarray:
    """The frame between two `BAND`-high bands, `top` written in the upper one and `bottom` in the lower."""
    from PIL import Image, ImageDraw

    height, width = frame.shape[:2]
    canvas = Image.new("RGB", (width, height + 2 * BAND), BACKGROUND)
    canvas.paste(Image.fromarray(np.ascontiguousarray(frame)), (0, BAND))
    draw = ImageDraw.Draw(canvas)
    for text, y, colour in ((top, 0, TEXT), (bottom, height + BAND, bottom_colour)):
        if text:
            font, text = _fit(draw, text, width - 16)
            draw.text((width / 2, y + BAND / 2), text, fill=colour, font=font, anchor="mm")
    return np.asarray(canvas)


@functools.lru_cache(maxsize=32)
def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def _fit(draw, text: str, width: float):
    """The largest font (at most BAND / 2 px) in which `text` fits `width`, shortened with an ellipsis if none does."""
    for size in range(BAND // 2, 9, -1):
        font = _font(size)
        if draw.textlength(text, font=font) <= width:
            return font, text
    while len(text) > 1 and draw.textlength(text + "…", font=font) > width:
        text = text[:-1]
    return font, text + "…"


def annotate(rollout: Rollout, detector=None, fps: int = FPS) -> list[np.ndarray]:
    """The video's frames: the instruction above every frame, the move below, the outcome held at the end."""
    if not rollout.frames:
        raise ValueError("the rollout has no frames; record it with render=True")
    top = f'"{rollout.sentence}"'
    frames = [compose(frame, top, caption) for frame, caption in zip(rollout.frames, rollout.captions, strict=True)]
    colour = SUCCESS_COLOUR if rollout.success else FAILURE_COLOUR
    last = compose(rollout.frames[-1], top, outcome_line(rollout.success, detector), colour)
    start = [frames[0]] * max(0, round(HOLD_START * fps) - 1)
    return start + frames + [last] * max(1, round(HOLD_END * fps))


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = FPS) -> Path:
    """Write uint8 RGB frames as an H.264 mp4 (yuv420p) at `path`, atomically; returns the path.

    The project's video writer (`narrated.demos.video_io.write_video`: a temporary file beside `path`,
    decoded and counted before it is renamed). Frames of odd width or height are padded by one edge
    pixel (H.264 in yuv420p needs even sizes).
    """
    from narrated.demos.video_io import write_video as encode

    if not frames:
        raise ValueError("no frames to write")
    shapes = {np.shape(frame) for frame in frames}
    if len(shapes) > 1 or len(next(iter(shapes))) != 3 or next(iter(shapes))[2] != 3:
        raise ValueError(f"frames must all be (height, width, 3) images of one size; got shapes {sorted(shapes)}")
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"the video path must end in .mp4, got {str(path)!r}")
    encode(path, [_even(np.asarray(frame, dtype=np.uint8)) for frame in frames], fps)
    return path


def _even(frame: np.ndarray) -> np.ndarray:
    height, width = frame.shape[:2]
    if height % 2 or width % 2:
        frame = np.pad(frame, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")
    return frame


def save_rollout_video(rollout: Rollout, path: str | Path, detector=None, fps: int = FPS) -> Path:
    """`annotate` the rollout and `write_video` it to `path` (mp4); returns the path."""
    return write_video(annotate(rollout, detector, fps), path, fps)
