"""Chains of goals from one sentence in cluttered scenes, closed loop on the reward detector."""

from __future__ import annotations

import numpy as np
import pytest

from narrated.config.instruct import Config, InstructionError
from narrated.policy.chain import ChainResult, footprint, lay_out, plan, report_lines, run_chain
from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.place import REGION_CENTRE, REGION_SIZE
from narrated.policy.instruct import DEFAULT_POLICY

DONE_WHEN = "put the duck in the red box, then put the orange to the left of the blue bowl and the can on the book"


class Always:
    """A reward detector that always says the same."""

    def __init__(self, verdict: bool) -> None:
        self.verdict, self.asked = verdict, []

    def reward(self, view, sentence) -> bool:
        self.asked.append(sentence)
        return self.verdict


@pytest.fixture(scope="module")
def policy():
    return load_policy(DEFAULT_POLICY)


def test_plan_grounds_each_goal_in_the_order_said():
    goals = plan(DONE_WHEN)
    assert [(g.subject, g.relation, g.reference) for g in goals] == [
        ("yellow duck", "in", "red box"), ("orange orange", "left of", "blue bowl"), ("red can", "on", "purple book")]
    assert goals[0].sentence == "put the yellow duck inside the red box"


def test_a_pronoun_and_a_colourless_mention_name_the_same_object():
    goals = plan("put the red cube in the box, then put it behind the bowl and then put the cube left of the book")
    assert {g.subject for g in goals} == {"red cube"}


@pytest.mark.parametrize(("sentence", "message"), [
    ("do not put the duck in the red box", "says what not to do"),
    ("put the duck in the box, then never put the cube in the bowl", "'never put the cube in the bowl'"),
    ("is the duck in the red box?", "question"),
    ("put the pink duck in the box", "'pink duck': there is no pink duck"),
    ("put the small duck in the box", "cannot tell objects apart by 'small'"),
    ("put the second duck in the box", "'second' picks one of several"),
    ("put the ducks in the box", "'ducks' asks for several"),
    ("put the three ducks in the box", "'three' asks for a count"),
    ("put the 2 cubes in the box", "'2' asks for a count"),
    ("put the duck in the red box, then put the cube in the blue box and the ball in the box", "'box' could be the "
     "red box or the blue box"),
    ("put the duck in the box, then put the tray left of the bowl", "cannot use 'tray' as the subject"),
    ("put the duck in the box and then dance around", "the clause 'dance around' states no goal"),
    ("put the red duck in the box, then put the red duck left of the red duck", "both the red duck"),
])
def test_refused_before_anything_moves(sentence, message):
    with pytest.raises(InstructionError, match=message) as caught:
        plan(sentence)
    assert "\n" not in str(caught.value)


def test_the_command_refuses_before_it_loads_a_policy(monkeypatch):
    from narrated.policy import instruct

    monkeypatch.setattr(instruct, "load", lambda path: pytest.fail("loaded a policy for a refused sentence"))
    with pytest.raises(InstructionError, match="not to do"):
        instruct.run(Config("don't put the duck in the red box"))


def test_layout_holds_every_named_object_and_distractors_apart():
    goals = plan("put the cube in the red box, then put the ball behind the book")
    for seed in range(5):
        objects = lay_out(goals, np.random.default_rng(seed))
        keys = [o.key for o in objects]
        assert 3 <= len(objects) <= 6 and len(set(keys)) == len(keys)
        assert {"red cube", "red box", "green ball", "purple book"} <= set(keys)
        assert any(k.endswith(" box") and k != "red box" for k in keys)  # another box, told apart by its colour
        for reference in ("red box", "purple book"):
            xy = np.asarray(next(o.xy for o in objects if o.key == reference))
            assert np.all(np.abs(xy - REGION_CENTRE) <= np.asarray(REGION_SIZE) / 2)
        for i, a in enumerate(objects):
            for b in objects[i + 1:]:
                assert np.linalg.norm(np.subtract(a.xy, b.xy)) > footprint(a.name) + footprint(b.name)
        assert lay_out(goals, np.random.default_rng(seed)) == objects


def test_a_chain_runs_closed_loop_and_is_deterministic(policy, tmp_path):
    config = Config("put the duck in the red box, then put the lego behind the book", video=tmp_path / "chain.mp4")
    scorer = Always(True)
    result = run_chain(config, policy, scorer=scorer)
    assert isinstance(result, ChainResult) and len(result.steps) == 2
    # after each placement: the goal, then every earlier one
    assert scorer.asked == ["the yellow duck is in the red box", "the blue lego is behind the purple book",
                            "the yellow duck is in the red box"]
    assert all(step.attempts == 1 and len(step.actions) == 5 for step in result.steps)
    assert len(result.steps[1].earlier) == 1 and (tmp_path / "chain.mp4").stat().st_size > 0
    again = run_chain(Config(config.sentence), policy, scorer=Always(True))
    assert again == result  # recorded or not, the same scene and moves
    lines = report_lines(result)
    assert lines[0] == f"instruction: {config.sentence}" and any("step 2/2" in line for line in lines)


def test_a_goal_the_detector_rejects_is_retried_and_reported(policy):
    scorer = Always(False)
    result = run_chain(Config("put the duck in the red box", retries=2), policy, scorer=scorer)
    (step,) = result.steps
    assert step.attempts == 3 and step.verdict.detector is False and result.completed("detector") == 0
    assert scorer.asked == ["the yellow duck is in the red box"] * 3
    open_loop = run_chain(Config("put the duck in the red box", retries=0), policy, scorer=Always(False))
    assert open_loop.steps[0].attempts == 1


def test_retries_are_checked():
    with pytest.raises(InstructionError, match="--retries"):
        Config("put the duck in the box", retries=-1)


def test_reset_options_lay_out_pick_and_keep_the_scene(policy):
    from narrated.policy.envs.clutter import Placed
    from narrated.policy.envs.place import HOLD_HEIGHT, PlaceObjectEnv

    objects = (Placed("red box", "box", "red", (0.0, -0.1)), Placed("purple book", "book", "purple", (0.0, 0.1)),
               Placed("yellow duck", "duck", "yellow", (-0.11, 0.0)), Placed("blue box", "box", "blue", (0.11, 0.15)))
    env = PlaceObjectEnv(**policy.env_kwargs())
    try:
        options = {"objects": objects, "subject": "yellow duck", "reference": "red box", "relation": "in"}
        observation, _ = env.reset(seed=1, options=options)
        duck, blue_box = env.handle("yellow duck"), env.handle("blue box")
        assert env.scene.held == duck and env.episode.task.reference_color == "red"
        np.testing.assert_allclose(env.scene.centre(duck), (*REGION_CENTRE, HOLD_HEIGHT), atol=1e-6)
        np.testing.assert_allclose(env.scene.centre(blue_box)[:2], (0.11, 0.15), atol=2e-3)
        terminated = False
        while not terminated:
            observation, _, terminated, _, _ = env.step(policy.act(observation))
        where = env.scene.centre(duck)
        env.reset(seed=2, options={"keep": True, "subject": "yellow duck", "reference": "purple book",
                                   "relation": "on"})
        np.testing.assert_allclose(env.scene.centre(blue_box)[:2], (0.11, 0.15), atol=2e-3)  # left as it was
        assert env.scene.held == duck and not np.allclose(env.scene.centre(duck), where)
    finally:
        env.close()


def test_without_the_detector_only_the_rule_is_reported(policy):
    result = run_chain(Config("put the duck in the red box, then put the lego behind the book", detector=False),
                       policy)
    assert all(step.attempts == 1 for step in result.steps)  # no judge, no retry
    lines = report_lines(result)
    assert "by the reward detector" not in lines[-1] and not any("broke" in line for line in lines)


def test_a_detector_that_cannot_be_loaded_is_one_line(policy, monkeypatch):
    from narrated.policy import rewards

    def broken():
        raise RuntimeError("no checkpoint here\nsecond line")

    monkeypatch.setattr(rewards, "load_detector", broken)
    with pytest.raises(InstructionError, match=r"cannot be loaded \(no checkpoint here\).*--no-detector") as caught:
        run_chain(Config("put the duck in the red box"), policy)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(("sentence", "message"), [
    ("put the duck in the box, then put the lego on the book", "states 2 goals"),
    ("is the duck in the red box?", "question"),
    ("do not put the duck in the red box", "not to do"),
])
def test_the_one_goal_api_refuses_chains_questions_and_negations(sentence, message):
    from narrated.policy.instruct import task_from_sentence

    with pytest.raises(InstructionError, match=message):
        task_from_sentence(sentence)
