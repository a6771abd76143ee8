"""``narrated instruct "put the lego inside the blue bowl"``: run a trained policy on a spoken-style instruction.

The command (`run`) carries out every goal of the sentence in a cluttered scene, each checked by the
reward detector and retried when it says the goal is not reached (`narrated.policy.chain`), printing
each step with the detector's and the rule's verdicts, and optionally writes one video of the chain.
`instruct` is the one-goal rollout of the Python API and the report's videos: a scene with the named
subject and reference only (objects never seen in training too), the subject starting in the gripper.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from narrated.config.instruct import Config, InstructionError
from narrated.goals import RELATIONS
from narrated.policy.chain import plan, read_goals, report_lines, run_chain
from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.place import PlaceObjectEnv
from narrated.policy.envs.tasks import Task, refusal, roles
from narrated.policy.rewards import load_detector
from narrated.policy.video import record_rollout, save_rollout_video
from narrated.seeds import TEST_SEED_START
from narrated.sim.assets import color_in, lookup
from narrated.staging import fetch

#: The multi-relation R_d policy shipped in the package (`narrated train-policy --task relations --reward learned`).
DEFAULT_POLICY = Path(__file__).parent / "default"


def task_from_sentence(sentence: str, relations: tuple[str, ...] | None = None):
    """The env `Task` an instruction names.

    Args:
        sentence: the instruction.
        relations: the relations the policy carries out (None: all six).

    Raises:
        InstructionError: unparseable sentence, a relation the policy lacks, an object the catalogue
            lacks, or objects the task family does not have for that relation; the message lists what is
            supported.
    """
    steps = read_goals(sentence)  # negations and questions refused, as by the command
    if len(steps) > 1:
        raise InstructionError(f"{sentence!r} states {len(steps)} goals; this function carries out one: give the "
                               "sentence to the `narrated instruct` command (narrated.policy.chain.run_chain)")
    goal = steps[0].goal
    relations = relations or RELATIONS
    if goal.relation not in relations:
        raise InstructionError(f"this policy carries out {', '.join(repr(r) for r in relations)}; {sentence!r} asks "
                               f"for {goal.relation!r}: use the default six-relation policy (no --policy)")
    references, subjects = roles(goal.relation)
    subject, reference = lookup(goal.subject), lookup(goal.object)
    for phrase, spec, allowed, role in ((goal.subject, subject, subjects, "subject"),
                                        (goal.object, reference, references, "reference")):
        if spec is None or spec.name not in allowed:
            what = (f"no object called {phrase!r} in the catalogue" if spec is None
                    else f"the robot cannot use {spec.name!r} as the {role} of {goal.relation!r}")
            known = ", ".join(sorted(allowed))
            raise InstructionError(f"{what}; {role}s for {goal.relation!r}: {known}")
    if subject.name == reference.name:
        raise InstructionError(f"the subject and the reference are both a {subject.name}; name two different objects")
    reason = refusal(subject.name, goal.relation, reference.name)  # physics said no (narrated.sim.affordances)
    if reason:
        raise InstructionError(reason)
    return Task(subject.name, reference.name, color_in(goal.object) or reference.default_color,
                color_in(goal.subject), relation=goal.relation)


def load(path: Path | None):
    """The policy at `path` (the shipped default if None), or an `InstructionError` that says how to get one."""
    path = DEFAULT_POLICY if path is None else fetch(path, what="--policy")
    if not (path / "config.json").exists():
        if path == DEFAULT_POLICY:
            raise InstructionError(f"the shipped policy is missing from {path}; reinstall narrated or pass --policy "
                                   "DIR (train one with `narrated train-policy --task relations`)")
        raise InstructionError(f"{path} is not a policy folder (no config.json); pass a folder written by "
                               "`narrated train-policy`, or leave --policy out to use the shipped policy")
    try:
        return load_policy(path)
    except (ValueError, KeyError, OSError, RuntimeError) as error:
        raise InstructionError(f"cannot load the policy in {path}: {str(error).splitlines()[0]}") from error


def instruct(config: Config, scorer=None) -> dict:
    """Run the policy once on the instruction; returns success (rule), the detector's verdict and the actions.

    With ``config.video`` the rollout is recorded by `narrated.policy.video` (viewing camera, the arm's
    path interpolated, the instruction and the outcome on the frames); the outcome is the same either way.
    """
    task = task_from_sentence(config.sentence)  # the sentence's own errors first
    policy = load(config.policy)
    task_from_sentence(config.sentence, policy.relations)
    env = PlaceObjectEnv(obs_mode=policy.obs_mode, task=task, instruction=config.sentence, **policy.env_kwargs())
    if env.goal_features != policy.goal_features:
        env.close()
        raise InstructionError(f"the policy expects {policy.goal_features} goal features but its goal encoding "
                               f"({policy.goal_encoding}) gives {env.goal_features} with this reward detector; "
                               "retrain it with `narrated train-policy --task relations`")
    try:
        rollout = record_rollout(env, policy.act, TEST_SEED_START + config.seed, render=config.video is not None)
        verdict = _detector_verdict(env, task, scorer) if config.detector else None
    finally:
        env.close()
    if config.video is not None:
        save_rollout_video(dataclasses.replace(rollout, sentence=config.sentence), config.video,
                           detector=verdict if isinstance(verdict, bool) else None)
    return {"sentence": task.sentence, "success": rollout.success, "detector": verdict, "actions": rollout.actions}


def _detector_verdict(env, task, scorer):
    if scorer is None:
        try:
            scorer = load_detector()
        except Exception as error:  # noqa: BLE001  (report, don't fail the rollout)
            return f"unavailable ({error})"
    try:
        return bool(scorer.reward(env.scene.render(segmentation=True), task.sentence))
    except ValueError as error:
        return f"no verdict ({error})"


def run(config: Config) -> None:
    """The `narrated instruct` command: the sentence's goals in clutter, closed loop (`narrated.policy.chain`)."""
    plan(config.sentence)  # the sentence's own errors before the policy is loaded
    result = run_chain(config, load(config.policy))  # an InstructionError is one line from the CLI's error boundary
    for line in report_lines(result):
        print(line)
    if config.video is not None:
        print(f"video: {config.video}")
