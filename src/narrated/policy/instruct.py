"""``narrated instruct "put the lego inside the blue bowl"``: run a trained policy on a spoken-style instruction.

Parses the sentence, builds a scene with the named subject and container (objects never seen in
training too), runs the policy, prints whether it succeeded by the ground-truth rule and what the
reward detector said, and optionally writes a video of the rollout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro


class InstructionError(ValueError):
    """An instruction this policy cannot carry out (unknown object, unsupported relation, not a container)."""


@dataclass(frozen=True)
class Config:
    """Instruct a trained pick-and-place policy with a sentence."""

    sentence: tyro.conf.Positional[str]
    """The instruction, e.g. "put the lego inside the blue bowl"."""
    policy: Path = Path("checkpoints/policy/object-oracle-seed0")
    """A policy folder written by `narrated train-policy`."""
    video: Path | None = None
    """Write an mp4 of the rollout here."""
    seed: int = 0
    """Layout seed (the container's position and yaw); test-range seeds."""
    detector: bool = True
    """Also ask the reward detector whether the goal was achieved."""


def task_from_sentence(sentence: str):
    """The env `Task` an instruction names.

    Raises:
        InstructionError: unparseable sentence, a relation other than "in", an object the catalogue
            lacks, or an object that is not a container.
    """
    from narrated.language import ParseError, parse_goal
    from narrated.policy.envs.place import Task
    from narrated.sim.assets import color_in, lookup

    try:
        goal = parse_goal(sentence)
    except ParseError as error:
        raise InstructionError(str(error)) from error
    if goal.relation != "in":
        raise InstructionError(f"this policy puts objects inside containers; {sentence!r} asks for "
                               f"{goal.relation!r}, which is not supported")
    subject, container = lookup(goal.subject), lookup(goal.object)
    for phrase, spec in ((goal.subject, subject), (goal.object, container)):
        if spec is None:
            from narrated.sim.assets import catalogue

            known = ", ".join(a.name for a in catalogue())
            raise InstructionError(f"no object called {phrase!r} in the catalogue; known objects: {known}")
    if not container.is_container:
        raise InstructionError(f"{goal.object!r} is not a container; containers: box, bowl, tray, basket")
    if subject.is_container:
        raise InstructionError(f"{goal.subject!r} is a container; the robot holds objects, not containers")
    return Task(subject.name, container.name, color_in(goal.object) or container.default_color,
                color_in(goal.subject))


def instruct(config: Config, scorer=None) -> dict:
    """Run the policy once on the instruction; returns success (rule), the detector's verdict and the frames."""
    from narrated.policy.checkpoint import load_policy
    from narrated.policy.envs.place import TEST_SEED_START, PlaceObjectEnv

    task = task_from_sentence(config.sentence)
    policy = load_policy(config.policy)
    env = PlaceObjectEnv(obs_mode=policy.obs_mode, task=task, render_mode="rgb_array")
    try:
        observation, _ = env.reset(seed=TEST_SEED_START + config.seed)
        frames, actions, terminated = [env.render()], [], False
        while not terminated:
            action = policy.act(observation)
            actions.append(action)
            observation, _, terminated, _, info = env.step(action)
            frames.append(env.render())
        verdict = None
        if config.detector:
            verdict = _detector_verdict(env, task, scorer)
    finally:
        env.close()
    if config.video is not None:
        import imageio

        Path(config.video).parent.mkdir(parents=True, exist_ok=True)
        imageio.mimwrite(config.video, [f for f in frames for _ in range(4)], fps=8)
    return {"sentence": task.sentence, "success": bool(info["is_success"]), "detector": verdict,
            "actions": actions, "frames": frames}


def _detector_verdict(env, task, scorer):
    if scorer is None:
        try:
            from narrated.policy.rewards import load_detector

            scorer = load_detector()
        except Exception as error:  # noqa: BLE001  (report, don't fail the rollout)
            return f"unavailable ({error})"
    try:
        return bool(scorer.reward(env.scene.render(segmentation=True), task.sentence))
    except ValueError as error:
        return f"no verdict ({error})"


def run(config: Config) -> None:
    """The `narrated instruct` command."""
    from narrated.policy.envs.place import ACTIONS

    try:
        result = instruct(config)
    except InstructionError as error:
        raise SystemExit(f"error: {error}") from error
    print(f"instruction: {result['sentence']}")
    print(f"actions: {', '.join(ACTIONS[a] for a in result['actions'])}")
    print(f"success (ground-truth rule): {result['success']}")
    print(f"reward detector says: {result['detector']}")
    if config.video is not None:
        print(f"video: {config.video}")
