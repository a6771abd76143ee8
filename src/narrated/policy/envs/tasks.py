"""What the pick-and-place envs ask for: tasks, episode layouts and the step schedule.

Two task families share one arm, one step schedule and one seed convention:

* ``"in"`` only (`sample_episode`, ``narrated/PlaceObject-v0``, the paper's task): a subject of
  `SUBJECTS` into a container of `CONTAINERS`, the container anywhere in the `REGION_SIZE` region.
* all six relations (`sample_relation_episode`, ``narrated/PlaceRelation-v0``): a relation drawn from
  `relations` (weights allowed), then a reference and a subject of one split (`RELATION_PAIRS`): every
  (subject, relation, reference) triple of the split's assets that physics allows, as
  `narrated.sim.affordances` decided by simulation (the gripper can hold the subject; for "in" the
  reference is a container the subject comes to rest inside, for "on" one whose top keeps it; any two
  different assets for the directional relations). `refusal` says why a triple is not in the family.

  A directional layout is kept only if the goal is reachable (`reachable`): some release points of
  the step schedule satisfy the relation with `REACH_MARGIN` to spare and the goal point is inside
  the reward detector's view; otherwise the reference is drawn again (still a pure function of the
  seed). Containers and supports are placed anywhere in the region, as in the "in" task.

Training draws episode seeds below `TEST_SEED_START`, evaluation uses seeds from it upward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.seeds import RELATION_EPISODE_STREAM, TEST_SEED_START, VALIDATION_SEED_START  # noqa: F401  (re-exported)
from narrated.sim import affordances
from narrated.sim.assets import catalogue

EPISODE_STEPS = 5
HOLD_HEIGHT = affordances.RELEASE_HEIGHT
REGION_CENTRE = (0.0, 0.0)
REGION_SIZE = (0.15, 0.40)
#: (forward/backward, left/right) move of each step, metres (see `narrated.policy.envs.place`).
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
SPLITS = ("seen", "unseen")


def relation_pairs(relation: str, split: str) -> tuple[tuple[str, str], ...]:
    """The (subject, reference) pairs of `split`'s assets whose triple with `relation` physics allows."""
    names = [spec.name for spec in catalogue(split=split)]
    return tuple((subject, reference) for reference in names for subject in names
                 if affordances.verdict(subject, relation, reference).allowed)


#: (subject, reference) pairs per relation and split; see the module docstring.
RELATION_PAIRS: dict[str, dict[str, tuple[tuple[str, str], ...]]] = {
    relation: {split: relation_pairs(relation, split) for split in SPLITS} for relation in RELATIONS
}
#: (references, subjects) of `RELATION_PAIRS` per relation and split: which assets appear in each role.
RELATION_ASSETS: dict[str, dict[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {
    relation: {split: (tuple(dict.fromkeys(r for _, r in pairs)), tuple(dict.fromkeys(s for s, _ in pairs)))
               for split, pairs in by_split.items()}
    for relation, by_split in RELATION_PAIRS.items()
}


def roles(relation: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(references, subjects) of every triple with `relation` that physics allows over the whole catalogue
    (an instruction may mix the splits: "put the duck in the basket")."""
    names = [spec.name for spec in catalogue()]
    allowed = [(s, r) for s in names for r in names if affordances.verdict(s, relation, r).allowed]
    return tuple(dict.fromkeys(r for _, r in allowed)), tuple(dict.fromkeys(s for s, _ in allowed))


def refusal(subject: str, relation: str, reference: str) -> str | None:
    """Why the family lacks a triple of catalogue assets and what it has instead (None: it has the triple, in
    a split or across them)."""
    verdict = affordances.verdict(subject, relation, reference)
    if verdict.allowed:
        return None
    names = [spec.name for spec in catalogue()]
    phrase = RELATION_PHRASES[relation]
    if not affordances.holdable(subject).allowed:
        options = [name for name in names if affordances.verdict(name, relation, reference).allowed]
        return f"{verdict.reason}; what the robot can put {phrase} the {reference}: {', '.join(options) or 'nothing'}"
    options = [name for name in names if affordances.verdict(subject, relation, name).allowed]
    return f"{verdict.reason}; the {subject} can go {phrase}: {', '.join(options) or 'nothing'}"


def weights_problem(weights, count: int = len(RELATIONS)) -> str | None:
    """What is wrong with relation sampling weights (None: nothing): `count` non-negative numbers, not all 0."""
    if weights is None:
        return None
    if len(weights) != count or not np.isfinite(weights).all() or min(weights) < 0 or sum(weights) <= 0:
        return f"relation weights must be {count} finite non-negative numbers, not all 0; got {tuple(weights)!r}"
    return None


def check_relations(relations, weights) -> tuple[str, ...] | None:
    """The env's `relations` as a tuple (None: the "in" task alone); `ValueError` for unknown relations or
    weights that `weights_problem` refuses."""
    if relations is None:
        if weights is not None:
            raise ValueError("relation_weights needs relations=")
        return None
    relations = tuple(relations)
    unknown = [r for r in relations if r not in RELATIONS]
    if not relations or unknown:
        raise ValueError(f"relations must be a non-empty subset of {', '.join(RELATIONS)}; got {relations!r}")
    problem = weights_problem(weights, len(relations))
    if problem:
        raise ValueError(problem.replace("relation weights", "relation_weights", 1))
    return relations


#: What a sentence says for each relation ("put the duck <phrase> the red box").
RELATION_PHRASES = {"in": "inside", "on": "on top of", "behind": "behind", "in front of": "in front of",
                    "left of": "to the left of", "right of": "to the right of"}
#: A directional goal must leave this much (m) beyond the relation rule's margins at some release point.
REACH_MARGIN = 0.02
#: Distance (m) the directional goal point keeps between the two objects' facing sides, beyond touching.
DIRECTIONAL_GAP = 0.03
#: Least distance (m) between the centres of the goal point and the reference, directional relations.
DIRECTIONAL_MIN = 0.09


@dataclass(frozen=True)
class Task:
    """What to put where, without the layout: the instruction's nouns resolved to catalogue assets.

    Attributes:
        subject: catalogue name of the object to place.
        reference: catalogue name of the object it is placed relative to (a container for "in").
        reference_color: colour of the reference (named in the sentence).
        subject_color: colour of the subject (None: the asset's default).
        relation: one of `narrated.goals.RELATIONS`.
    """

    subject: str
    reference: str
    reference_color: str
    subject_color: str | None = None
    relation: str = "in"

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise ValueError(f"unsupported relation {self.relation!r}; supported: {', '.join(RELATIONS)}")

    @property
    def container(self) -> str:
        """The reference (the name of the "in" task, where it is always a container)."""
        return self.reference

    @property
    def container_color(self) -> str:
        return self.reference_color

    @property
    def goal(self):
        from narrated.goals import Goal

        return Goal(self.subject, self.relation, f"{self.reference_color} {self.reference}")

    @property
    def sentence(self) -> str:
        return f"put the {self.subject} {RELATION_PHRASES[self.relation]} the {self.reference_color} {self.reference}"


@dataclass(frozen=True)
class Episode:
    """One episode's layout, a pure function of its seed.

    Attributes:
        seed: the episode seed.
        task: subject, relation, reference and colours.
        reference_xy: the reference's AABB centre on the table (m).
        reference_yaw: the reference's yaw (rad).
    """

    seed: int
    task: Task
    reference_xy: tuple[float, float]
    reference_yaw: float

    @property
    def container_xy(self) -> tuple[float, float]:
        return self.reference_xy

    @property
    def container_yaw(self) -> float:
        return self.reference_yaw


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be 'seen' or 'unseen', got {split!r}")


def _region_pose(rng: np.random.Generator) -> tuple[tuple[float, float], float]:
    offset = (rng.uniform(-0.5, 0.5, size=2) * np.asarray(REGION_SIZE)).tolist()
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    return (REGION_CENTRE[0] + offset[0], REGION_CENTRE[1] + offset[1]), yaw


def sample_episode(seed: int, split: str = "seen", task: Task | None = None) -> Episode:
    """The "in" task's episode of a seed: the task (unless given) from `split`'s assets, then the container's pose."""
    from narrated.sim.assets import COLORS

    _check_split(split)
    rng = np.random.default_rng(seed)
    drawn = Task(
        subject=str(rng.choice(SUBJECTS[split])),
        reference=str(rng.choice(CONTAINERS[split])),
        reference_color=str(rng.choice(sorted(COLORS))),
    )
    xy, yaw = _region_pose(rng)
    return Episode(seed, task or drawn, xy, yaw)


def sample_task(rng: np.random.Generator, split: str, relations: tuple[str, ...],
                weights: tuple[float, ...] | None = None) -> Task:
    """A task of the six-relation family: a relation (by `weights`), then its reference, subject and colours."""
    from narrated.sim.assets import COLORS

    probabilities = None if weights is None else np.asarray(weights, float) / np.sum(weights)
    relation = str(relations[int(rng.choice(len(relations), p=probabilities))])
    pairs = RELATION_PAIRS[relation][split]
    reference = str(rng.choice(sorted({r for _, r in pairs})))
    subject = str(rng.choice([s for s, r in pairs if r == reference]))
    return Task(subject, reference, str(rng.choice(sorted(COLORS))), relation=relation)


def sample_relation_episode(seed: int, split: str = "seen", relations: tuple[str, ...] = RELATIONS,
                            weights: tuple[float, ...] | None = None, task: Task | None = None) -> Episode:
    """The six-relation family's episode of a seed (see the module docstring); `task` fixes the task."""
    _check_split(split)
    rng = np.random.default_rng([seed, RELATION_EPISODE_STREAM])
    task = task or sample_task(rng, split, relations, weights)
    for _ in range(200):
        xy, yaw = _region_pose(rng)
        if task.relation not in DIRECTIONAL or reachable(task, xy):
            return Episode(seed, task, xy, yaw)
    raise RuntimeError(f"no reachable layout for {task.sentence!r} (episode {seed})")


def release_offsets(actions: np.ndarray) -> np.ndarray:
    """Gripper displacement (x, y) after each action sequence of `actions` (N, T) -> (N, 2), in metres."""
    actions = np.asarray(actions)
    schedule = np.asarray(STEP_SCHEDULE)[: actions.shape[-1]]
    return (DIRECTIONS[actions] * schedule[None]).sum(axis=1)


def all_release_points() -> np.ndarray:
    """The (4^T, 2) table positions where the subject can be released, from the region centre."""
    import itertools

    sequences = np.array(list(itertools.product(range(len(ACTIONS)), repeat=EPISODE_STEPS)))
    return np.asarray(REGION_CENTRE) + release_offsets(sequences)


def relation_axis(relation: str) -> np.ndarray:
    """The unit table direction (x, y) of a directional relation, as the default camera sees it."""
    from narrated.sim import placement
    from narrated.sim.camera import Camera

    camera = Camera()
    return placement.relation_axis(relation, camera.right[:2], camera.forward[:2])


def directional_goal_xy(relation: str, reference_xy, reference_half: float, subject_half: float) -> np.ndarray:
    """The directional goal point: along the relation's axis, the two objects `DIRECTIONAL_GAP` apart."""
    distance = max(DIRECTIONAL_MIN, reference_half + subject_half + DIRECTIONAL_GAP)
    return np.asarray(reference_xy, float) + relation_axis(relation) * distance


def reachable(task: Task, reference_xy, points: np.ndarray | None = None) -> bool:
    """Whether a directional task's goal can be reached from `reference_xy` (see the module docstring)."""
    from narrated.sim.relations import AXIS_RATIO, MARGIN

    points = all_release_points() if points is None else points
    axis = relation_axis(task.relation)
    across = np.array([-axis[1], axis[0]])
    offsets = points - np.asarray(reference_xy)
    along, side = offsets @ axis, np.abs(offsets @ across)
    ok = (along > MARGIN + REACH_MARGIN + DIRECTIONAL_MIN / 2) & (along * AXIS_RATIO > side + REACH_MARGIN)
    goal = directional_goal_xy(task.relation, reference_xy, *_largest_halves(task))  # the farthest goal
    near_goal = np.linalg.norm(points - goal, axis=1).min() < 0.02
    return bool(ok.sum() >= 8 and near_goal and _in_detector_view(goal))


def _largest_halves(task: Task) -> tuple[float, float]:
    """Half the largest horizontal side of the reference and of the subject, at least 6 and 3 cm."""
    from narrated.sim.assets import asset

    reference, subject = (max(affordances.footprint(asset(name))) / 2 for name in (task.reference, task.subject))
    return max(0.06, reference), max(0.03, subject)


def _in_detector_view(xy, margin: int = 4) -> bool:
    from narrated.sim.camera import Camera

    camera = Camera(64, 64)
    pixel = camera.world_to_pixel(np.array([[xy[0], xy[1], 0.03]]))[0]
    return bool(margin <= pixel[0] <= 64 - margin and margin <= pixel[1] <= 64 - margin)
