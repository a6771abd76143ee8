"""A whole task from one sentence: its goals carried out one after another in a cluttered scene, each
checked by the learned reward (issue 22).

`plan` reads the sentence's goals (`narrated.language.sequence`) and grounds every noun phrase in the
catalogue (`ground`): a word it cannot honour — a colour the catalogue lacks, a count, an ordinal, an
attribute such as "small" — is refused by name, as is an object the task family cannot use in that role,
all before anything moves. `lay_out` puts every object a goal names on the table plus distractors (3-6
objects, one of the same kind as a named one told apart by colour where the sentence names a colour):
the references inside the policy's region, where the shipped policy was trained to find them, the
subjects and distractors beside it, every goal point clear of the others. `run_chain` then carries the
goals out in one `PlaceObjectEnv`: the subject is picked up where it stands (`envs.clutter.pick_path`),
the placement policy places it, and the next goal starts from the scene that results.

Closed loop: after each placement the reward detector judges the goal and every earlier one; a goal it
says is not reached is tried again (up to ``retries`` times; each try picks the subject up again and
changes the policy's least sure move of the first try, its k-th least sure on the k-th retry, to its
second best), and an earlier goal it says a later step broke is reported. The simulator's rule only
scores: it is printed beside the detector's verdict and never steers anything.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from narrated.config.instruct import Config, InstructionError
from narrated.goals import DIRECTIONAL, RELATIONS, Goal
from narrated.language import ParseError
from narrated.language.sequence import SequencedGoal, UnsupportedInstructionError, parse_sequence
from narrated.policy.envs.clutter import Placed
from narrated.policy.envs.place import ACTIONS, REGION_CENTRE, REGION_SIZE, PlaceObjectEnv
from narrated.policy.envs.tasks import (
    RELATION_PHRASES,
    Task,
    directional_goal_xy,
    reachable,
    refusal,
    roles,
)
from narrated.policy.video import annotate, record_rollout, write_video
from narrated.seeds import TEST_SEED_START
from narrated.sim import affordances
from narrated.sim.assets import COLORS, AssetSpec, asset, catalogue, lookup

#: Objects on the table: at least this many (distractors fill up), distractors stop at the most.
OBJECTS = (3, 6)
#: Where subjects and distractors stand (x bands beside the region, y across it; m): in view, in reach.
BESIDE_X = ((-0.14, -0.09), (0.09, 0.13))
BESIDE_Y = (-0.19, 0.19)
#: Free space (m) kept between two objects' footprints, and around a goal point.
CLEARANCE = 0.025
#: Layouts drawn before a sentence's scene is given up, and spots tried for each object of one.
LAYOUT_TRIES, SPOT_TRIES = 200, 40
#: The detector's verdict when it is not asked (``--no-detector``).
NOT_ASKED = "not asked (--no-detector)"
#: Words a user may mean as a colour that the catalogue has no paint for.
OTHER_COLOURS = frozenset("pink brown grey gray silver gold golden cyan magenta beige violet turquoise navy "
                          "maroon teal lime olive crimson scarlet".split())
COUNTS = frozenset("two three four five six seven eight nine ten both all every each several many few some "
                   "pair couple dozen".split())
ORDINALS = frozenset("first second third fourth fifth last next other another same former latter".split())
#: Words the parser may leave in a phrase that name nothing about the object.
NEUTRAL = frozenset({"the", "a", "an", "this", "that"})


@dataclass(frozen=True)
class Mention:
    """A noun phrase grounded in the catalogue: which asset, and the colour it names (None: none named)."""

    phrase: str
    spec: AssetSpec
    color: str | None


@dataclass(frozen=True)
class ChainGoal:
    """One goal of a chain, grounded.

    Attributes:
        goal: the parsed goal (the user's phrases).
        clause: the words it was read from.
        subject: key of the object to move (``"yellow duck"``).
        reference: key of the reference (``"red box"``).
        relation: one of `RELATIONS`.
    """

    goal: Goal
    clause: str
    subject: str
    reference: str
    relation: str

    @property
    def sentence(self) -> str:
        """The instruction of this goal alone ("put the yellow duck inside the red box")."""
        return f"put the {_spoken(self.subject)} {RELATION_PHRASES[self.relation]} the {_spoken(self.reference)}"

    @property
    def statement(self) -> str:
        """What the reward detector is asked ("the yellow duck is in the red box")."""
        return Goal(self.subject, self.relation, self.reference).sentence()


def _spoken(key: str) -> str:
    """An object's key as said: "orange orange" is "orange"."""
    colour, name = key.split(" ", 1)
    return name if colour == name else key


@dataclass(frozen=True)
class Verdict:
    """Whether a goal holds: the reward detector's verdict (or why it has none) and the rule's."""

    detector: bool | str
    rule: bool


@dataclass(frozen=True)
class Step:
    """One goal carried out.

    Attributes:
        goal: the goal.
        attempts: tries made (1 + retries used).
        actions: the last try's moves.
        verdict: after the last try.
        earlier: the earlier goals' verdicts after this step, in order.
    """

    goal: ChainGoal
    attempts: int
    actions: tuple[int, ...]
    verdict: Verdict
    earlier: tuple[Verdict, ...]


@dataclass(frozen=True)
class ChainResult:
    """A sentence carried out: the scene it started from and each step."""

    sentence: str
    objects: tuple[Placed, ...]
    steps: tuple[Step, ...]

    def completed(self, judge: str = "rule") -> int:
        """Consecutive goals done from the first (``judge``: "rule" or "detector"), counted at the end of each step."""
        done = 0
        for step in self.steps:
            ok = step.verdict.rule if judge == "rule" else step.verdict.detector is True
            if not ok:
                break
            done += 1
        return done


# --------------------------------------------------------------------------------------- planning


def ground(phrase: str) -> Mention:
    """The catalogue asset and colour a noun phrase names; `InstructionError` naming a word it cannot honour."""
    spec = lookup(phrase)
    words = phrase.lower().replace("-", " ").split()
    count = next((w for w in words if w in COUNTS or w.isdigit()), None)
    if count is not None:
        raise InstructionError(f"{phrase!r}: {count!r} asks for a count; a goal moves one object, e.g. 'the "
                               f"{(spec.name if spec else words[-1].rstrip('s'))}'")
    singular = lookup(" ".join([*words[:-1], words[-1][:-1]])) if words[-1].endswith("s") else None
    if spec is None and singular is not None:
        raise InstructionError(f"{phrase!r}: {words[-1]!r} asks for several; a goal moves one object, e.g. "
                               f"'the {singular.name}'")
    if spec is None:
        raise InstructionError(f"no object called {phrase!r} in the catalogue; objects: "
                               f"{', '.join(a.name for a in catalogue())}")
    name = max((n.split() for n in spec.names if _contains(words, n.split())), key=len)
    start = next(i for i in range(len(words)) if words[i : i + len(name)] == name)
    rest = [w for w in words[:start] + words[start + len(name) :] if w not in NEUTRAL]
    colours = [w for w in rest if w in COLORS]
    for word in rest:
        if word in COLORS:
            continue
        raise InstructionError(f"{phrase!r}: {_why_not(word, spec)}")
    if len(set(colours)) > 1:
        raise InstructionError(f"{phrase!r} names two colours ({' and '.join(colours)}); an object has one")
    return Mention(phrase, spec, colours[0] if colours else None)


def _contains(words: list[str], name: list[str]) -> bool:
    return any(words[i : i + len(name)] == name for i in range(len(words) - len(name) + 1))


def _why_not(word: str, spec: AssetSpec) -> str:
    if word in OTHER_COLOURS:
        return f"there is no {word} {spec.name}: the catalogue's colours are {', '.join(COLORS)}"
    if word in ORDINALS:
        return f"{word!r} picks one of several by order, which the scene cannot tell; name it by its colour"
    return f"the robot cannot tell objects apart by {word!r}; name the {spec.name} by its colour"


def read_goals(sentence: str) -> tuple[SequencedGoal, ...]:
    """`parse_sequence`, its refusals as `InstructionError`s that name the supported relations."""
    try:
        return parse_sequence(sentence)
    except ParseError as error:
        known = ", ".join(RELATIONS)
        hint = "" if known in str(error) or isinstance(error, UnsupportedInstructionError) else (
            f"; supported relations: {known}")
        raise InstructionError(f"{error}{hint}") from error


def plan(sentence: str, relations: tuple[str, ...] = RELATIONS) -> tuple[ChainGoal, ...]:
    """The sentence's goals grounded in the catalogue, each checked against the task family.

    Raises:
        InstructionError: an unparseable or refused sentence or clause, a word that cannot be grounded, an
            object the family cannot use in its role, a relation the policy lacks; the message says which.
    """
    steps = read_goals(sentence)
    mentions = [(ground(step.goal.subject), ground(step.goal.object)) for step in steps]
    keys = _keys([m for pair in mentions for m in pair])
    goals = []
    for step, (subject, reference) in zip(steps, mentions, strict=True):
        goals.append(_check(step, subject, reference, keys, relations))
    return tuple(goals)


def _keys(mentions: list[Mention]) -> dict[str, str]:
    """Each phrase's object key: a phrase without a colour is the one object of its kind the sentence colours."""
    named: dict[str, list[str]] = {}
    for mention in mentions:
        if mention.color is not None and mention.color not in named.setdefault(mention.spec.name, []):
            named[mention.spec.name].append(mention.color)
        named.setdefault(mention.spec.name, [])
    keys = {}
    for mention in mentions:
        colours = named[mention.spec.name]
        if mention.color is None and len(colours) > 1:
            which = " or the ".join(f"{c} {mention.spec.name}" for c in colours)
            raise InstructionError(f"{mention.phrase!r} could be the {which}; say which by its colour")
        color = mention.color or (colours[0] if colours else mention.spec.default_color)
        keys[mention.phrase] = f"{color} {mention.spec.name}"
    return keys


def _check(step: SequencedGoal, subject: Mention, reference: Mention, keys: dict[str, str],
           relations: tuple[str, ...]) -> ChainGoal:
    relation = step.goal.relation
    if relation not in relations:
        raise InstructionError(f"this policy carries out {', '.join(repr(r) for r in relations)}; {step.clause!r} asks "
                               f"for {relation!r}: use the default six-relation policy (no --policy)")
    references, subjects = roles(relation)
    for mention, allowed, role in ((subject, subjects, "subject"), (reference, references, "reference")):
        if mention.spec.name not in allowed:
            raise InstructionError(f"the robot cannot use {mention.spec.name!r} as the {role} of {relation!r} "
                                   f"(in {step.clause!r}); {role}s for {relation!r}: {', '.join(sorted(allowed))}")
    subject_key, reference_key = keys[subject.phrase], keys[reference.phrase]
    if subject_key == reference_key:
        raise InstructionError(f"{step.clause!r}: the subject and the reference are both the {subject_key}; "
                               "name two different objects")
    # two of a kind told apart by colour stand beside each other; physics decides the other pairs
    reason = None if subject.spec.name == reference.spec.name and relation in DIRECTIONAL else refusal(
        subject.spec.name, relation, reference.spec.name)
    if reason:
        raise InstructionError(f"{step.clause!r}: {reason}")
    return ChainGoal(step.goal, step.clause, subject_key, reference_key, relation)


# --------------------------------------------------------------------------------------- layout


def footprint(name: str) -> float:
    """Half the diagonal (m) of an asset's footprint on the table (`narrated.sim.affordances.footprint`)."""
    return float(np.hypot(*affordances.footprint(asset(name))) / 2)


def lay_out(goals: tuple[ChainGoal, ...], rng: np.random.Generator) -> tuple[Placed, ...]:
    """The scene of a chain: every named object plus distractors (see the module docstring).

    The references go across the region's width, one to a slot, in a random order; then each directional
    goal's point must be reachable and clear of the other references and goal points; then the subjects
    and distractors take spots beside the region clear of every object and goal point.

    Raises:
        InstructionError: no layout of `LAYOUT_TRIES` keeps every object and goal point apart.
    """
    named = list(dict.fromkeys(k for g in goals for k in (g.subject, g.reference)))
    coloured = [k for g in goals for k, phrase in ((g.subject, g.goal.subject), (g.reference, g.goal.object))
                if ground(phrase).color is not None]
    objects = named + _distractors(named, list(dict.fromkeys(coloured)), rng)
    references = list(dict.fromkeys(g.reference for g in goals))
    for _ in range(LAYOUT_TRIES):
        placed = _place_references(references, rng)
        points = None if placed is None else _goal_points(goals, placed)
        if points is not None:
            placed = _place_beside([k for k in objects if k not in references], placed, points, rng)
            if placed is not None:
                return tuple(placed)
    raise InstructionError(f"cannot lay out {len(named)} objects so that every goal of the sentence can be reached "
                           "with room to spare; give fewer goals or fewer objects")


def _distractors(named: list[str], coloured: list[str], rng: np.random.Generator) -> list[str]:
    """1-2 distractors (3-6 objects in all): first, if the sentence tells an object by its colour, one of its kind
    in another colour; then other kinds."""
    kinds = {key.split()[-1] for key in named}
    want = max(OBJECTS[0], min(OBJECTS[1], len(named) + int(rng.integers(1, 3)))) - len(named)
    chosen: list[str] = []
    if want > 0 and coloured:  # the same kind in another colour: the colour is what tells them apart
        key = coloured[int(rng.integers(len(coloured)))]
        colour, name = key.split()[0], key.split()[-1]
        others = [c for c in sorted(COLORS) if f"{c} {name}" not in named and c != colour]
        chosen.append(f"{others[int(rng.integers(len(others)))]} {name}")
    pool = [a.name for a in catalogue() if a.name not in kinds]
    while len(chosen) < want and pool:
        name = pool.pop(int(rng.integers(len(pool))))
        chosen.append(f"{sorted(COLORS)[int(rng.integers(len(COLORS)))]} {name}")
    return chosen


def _placed(key: str, xy, rng: np.random.Generator) -> Placed:
    return Placed(key, key.split()[-1], key.split()[0], (float(xy[0]), float(xy[1])), float(rng.uniform(-np.pi, np.pi)))


def _clear(xy, radius: float, placed: list[Placed], points=()) -> bool:
    """Whether a footprint of `radius` at `xy` keeps `CLEARANCE` from every placed object and goal point."""
    return all(np.linalg.norm(np.subtract(xy, other.xy)) >= radius + footprint(other.name) + CLEARANCE
               for other in placed) and all(np.linalg.norm(np.subtract(xy, point)) >= radius + reach
                                            for point, reach in points)


def _place_references(references: list[str], rng: np.random.Generator) -> list[Placed] | None:
    """The references one to a slot across the region's width, in a random order; None if two overlap."""
    width = REGION_SIZE[1] / len(references)
    placed: list[Placed] = []
    for slot, key in zip(rng.permutation(len(references)), references, strict=True):
        xy = (REGION_CENTRE[0] + rng.uniform(-0.5, 0.5) * REGION_SIZE[0],
              REGION_CENTRE[1] - REGION_SIZE[1] / 2 + (slot + rng.uniform(0.2, 0.8)) * width)
        if not _clear(xy, footprint(key.split()[-1]), placed):
            return None
        placed.append(_placed(key, xy, rng))
    return placed


def _goal_points(goals: tuple[ChainGoal, ...], placed: list[Placed]) -> list[tuple[np.ndarray, float]] | None:
    """(point, the subject's footprint) of each directional goal; None if one is unreachable or on another
    reference."""
    where = {p.key: p for p in placed}
    points: list[tuple[np.ndarray, float]] = []
    for goal in goals:
        if goal.relation not in DIRECTIONAL:
            continue
        reference, subject = where[goal.reference], goal.subject.split()[-1]
        task = Task(subject, reference.name, reference.color, goal.subject.split()[0], goal.relation)
        if not reachable(task, reference.xy):
            return None
        point = directional_goal_xy(goal.relation, reference.xy, footprint(reference.name), footprint(subject))
        # not on another reference (they stay where they are); other goals' points may coincide: goals come one
        # after the other, and the detector's check after each says whether a later one undid an earlier one
        if any(np.linalg.norm(point - p.xy) < footprint(p.name) for p in placed if p.key != goal.reference):
            return None
        points.append((point, footprint(subject)))
    return points


def _place_beside(keys: list[str], placed: list[Placed], points, rng: np.random.Generator) -> list[Placed] | None:
    """`keys` at spots beside the region (the first of `SPOT_TRIES` clear ones each); None if one finds none."""
    placed = list(placed)
    for key in keys:
        for _ in range(SPOT_TRIES):
            xy = (rng.uniform(*BESIDE_X[int(rng.integers(2))]), rng.uniform(*BESIDE_Y))
            if _clear(xy, footprint(key.split()[-1]), placed, points):
                placed.append(_placed(key, xy, rng))
                break
        else:
            return None
    return placed


# --------------------------------------------------------------------------------------- running


def run_chain(config: Config, policy, scorer=None) -> ChainResult:
    """Carry out `config.sentence` with `policy` (a loaded `narrated.policy.checkpoint.Policy`).

    Args:
        config: the instruct command's settings (sentence, seed, retries, video, detector).
        policy: the placement policy.
        scorer: the reward detector (`RewardDetector.load()` if None and ``config.detector``).
    """
    from narrated.policy.rewards import load_detector  # torch, only when a chain runs

    goals = plan(config.sentence, policy.relations)  # every refusal before anything moves
    seed = TEST_SEED_START + config.seed
    objects = lay_out(goals, np.random.default_rng([seed, len(goals)]))
    if config.detector and scorer is None:
        try:
            scorer = load_detector()
        except (OSError, ValueError, KeyError, RuntimeError) as error:
            raise InstructionError(f"the reward detector that closes the loop cannot be loaded "
                                   f"({str(error).splitlines()[0]}); reinstall narrated, or pass --no-detector "
                                   "to run open loop, scored by the rule only") from error
    env = PlaceObjectEnv(obs_mode=policy.obs_mode, task=None, instruction=goals[0].sentence, **policy.env_kwargs())
    if env.goal_features != policy.goal_features:
        env.close()
        raise InstructionError(f"the policy expects {policy.goal_features} goal features but its goal encoding "
                               f"({policy.goal_encoding}) gives {env.goal_features}; retrain it with "
                               "`narrated train-policy --task relations`")
    steps, clips = [], []
    try:
        for index, goal in enumerate(goals):
            env.instruction = goal.sentence
            margins: list[float] = []
            for attempt in range(1 + config.retries):
                options = {"subject": goal.subject, "reference": goal.reference, "relation": goal.relation}
                options.update({"objects": objects} if index == 0 and attempt == 0 else {"keep": True})
                act = _policy_with_flip(policy, margins, attempt)
                rollout = record_rollout(env, act, seed + index, render=config.video is not None, options=options,
                                         frames_per_move=4, slow_fall=False)
                verdict = _verdict(env, goal, scorer)
                if config.video is not None:
                    clips.append((rollout, goal, index, attempt, verdict))
                if verdict.detector is True or scorer is None:
                    break
            earlier = tuple(_verdict(env, before, scorer) for before in goals[:index])
            steps.append(Step(goal, attempt + 1, tuple(rollout.actions), verdict, earlier))
    finally:
        env.close()
    result = ChainResult(config.sentence, objects, tuple(steps))
    if config.video is not None:
        _save_video(result, clips, config.video)
    return result


def _policy_with_flip(policy, margins: list[float], attempt: int):
    """The greedy policy; on retry k, its k-th least sure move of the first try (by Q margin) is its second best."""
    flip_at = None
    if attempt > 0 and margins:
        flip_at = int(np.argsort(margins)[(attempt - 1) % len(margins)])
    step = [0]

    def act(observation) -> int:
        values = np.asarray(policy.q_values(observation), dtype=float)
        order = np.argsort(-values, kind="stable")
        if attempt == 0:
            margins.append(float(values[order[0]] - values[order[1]]))
        action = int(order[1] if step[0] == flip_at else order[0])
        step[0] += 1
        return action

    return act


def _verdict(env: PlaceObjectEnv, goal: ChainGoal, scorer) -> Verdict:
    scene = env.scene
    rule = goal.relation in scene.relations(env.handle(goal.subject), env.handle(goal.reference))
    if scorer is None:
        return Verdict(NOT_ASKED, rule)
    try:
        return Verdict(bool(scorer.reward(scene.render(segmentation=True), goal.statement)), rule)
    except ValueError as error:  # the detector did not find an object (hidden, fallen off the view)
        return Verdict(f"no verdict ({str(error).splitlines()[0]})", rule)


def _save_video(result: ChainResult, clips, path) -> None:
    frames = []
    total = len(result.steps)
    for rollout, goal, index, attempt, verdict in clips:
        title = f"{index + 1}/{total}: {goal.sentence}" + (f" (try {attempt + 1})" if attempt else "")
        detector = verdict.detector if isinstance(verdict.detector, bool) else None
        frames += annotate(dataclasses.replace(rollout, sentence=title, success=verdict.rule), detector)
    write_video(frames, path)


def report_lines(result: ChainResult) -> list[str]:
    """What `narrated instruct` prints: each step with the detector's and the rule's verdicts."""
    lines = [f"instruction: {result.sentence}",
             "scene: " + ", ".join(p.key for p in result.objects)]
    for number, step in enumerate(result.steps, 1):
        tries = f" ({step.attempts} tries)" if step.attempts > 1 else ""
        lines.append(f"step {number}/{len(result.steps)}: {step.goal.sentence}{tries}")
        lines.append(f"  actions: {', '.join(ACTIONS[a] for a in step.actions)}")
        lines.append(f"  reward detector says: {_say(step.verdict.detector)}; "
                     f"success (ground-truth rule): {step.verdict.rule}")
        if step.earlier:
            count = len(step.earlier)
            by_detector = (f"{sum(v.detector is True for v in step.earlier)}/{count} by the reward detector, "
                           if step.verdict.detector != NOT_ASKED else "")
            lines.append(f"  earlier goals still holding: {by_detector}{sum(v.rule for v in step.earlier)}/{count} "
                         "by the rule")
        for earlier, verdict in zip(result.steps, step.earlier, strict=False):
            if verdict.detector not in (True, NOT_ASKED) or not verdict.rule:
                lines.append(f"  broke an earlier goal? {earlier.goal.sentence} (reward detector: "
                             f"{_say(verdict.detector)}; rule: {verdict.rule})")
    total = len(result.steps)
    asked = any(step.verdict.detector != NOT_ASKED for step in result.steps)
    by_detector = f"{result.completed('detector')}/{total} goals in a row by the reward detector, " if asked else ""
    lines.append(f"completed: {by_detector}{result.completed('rule')}/{total} by the ground-truth rule")
    return lines


def _say(detector: bool | str) -> str:
    if isinstance(detector, bool):
        return "reached" if detector else "not reached"
    return detector


__all__ = ["ChainGoal", "ChainResult", "Step", "Verdict", "ground", "lay_out", "plan", "read_goals", "report_lines",
           "run_chain"]
