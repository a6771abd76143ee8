"""Success detection that resists near misses, and top-k retrieval on the Fig. 4 pool, for every relation.

**The near-miss set** (`build_near_miss`): final-frame images of two assets of a split, never used for
training, drawn from ``default_rng(PROBE_SEED_BASE + NEAR_MISS_OFFSET + seed)``. Per relation, half are
*clear positives*, exactly as Table 1's (`narrated.reward.evaluation.build_benchmark`): the pair placed
in the relation by `narrated.sim.placement`, the rule holding after physics settles, and no threshold of
the rule within `UNDECIDABLE` (`rule_robustness`). The other half are *near misses*: once physics has
settled, the subject's centre lies `NEAR_BAND` (1-6 cm) outside the relation's region by
`narrated.sim.progress.region_distance`, and the rule says the relation does not hold:

* ``in``: beside the container, or dropped on its rim and come to rest there or just outside it;
* ``on``: dropped over the support's edge: overhanging it, leaning on it, or fallen just beside it;
* ``behind`` / ``in front of`` / ``left of`` / ``right of``: short of the rule's 4 cm margin or turned off
  the axis past its 0.5 axis ratio, standing on the table (never in or on the reference).

Drop points are targeted, not blind: candidate centres around the reference are kept when their
region distance before physics lies inside the band (shrunk by `BAND_SLACK`), one of them is tried, and
the settled state decides. The sentence is narration-style (`narrated.sim.narration.narrate`) and names
the relation whichever the label, so every near miss the detector accepts is a false success.

A subject whose centre is over the container's floor but which rests on the rim is not in the band (region
distance is horizontal: it is 0 there) and so not in the set; the band is the near misses a 2D view can
decide.

**Metrics.** `success_detection`: precision, recall and F1 (`metrics.detection`) of the detector's binary
decision (score > predicted threshold) per relation and overall, and the false-success rate (near misses
called a success). `retrieval_precision`: the top-k precision on the Fig. 4 pool
(`narrated.reward.figures.retrieval_pool`: 75 renders of an orange and a bowl) of every relation, ranked by
score - predicted threshold, the quantity the reward decides by; for "on", which a bowl cannot show, the same
protocol with the book as the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from narrated.config.choices import Split
from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.progressbar import bar
from narrated.reward.evaluation import UNDECIDABLE, rule_robustness
from narrated.reward.figures import retrieval_pool
from narrated.reward.quality.metrics import Detection, detection, top_k_precision
from narrated.reward.scenes import PLACEMENT_AREA, BoxExamples, PairRenderer, references_for, subjects_for
from narrated.seeds import MAX_PROBE_SEEDS, NEAR_MISS_OFFSET, PROBE_SEED_BASE
from narrated.sim.assets import COLORS, AssetSpec
from narrated.sim.narration import narrate
from narrated.sim.placement import within
from narrated.sim.progress import region_distance
from narrated.sim.relations import BodyState

#: A near miss's settled region distance (m): at least a centimetre out, at most six.
NEAR_BAND = (0.01, 0.06)
#: Drop points are drawn this far (m) inside the band, so that the few millimetres physics moves a subject
#: rarely take it out.
BAND_SLACK = 0.003
#: Candidate drop points drawn per try, uniform in a disc around the reference.
CANDIDATES = 64
#: The disc's radius: the reference's largest half-extent plus this (m).
REACH = 0.08
#: How high (m) above the reference's top the subject's lowest point starts for "in" and "on": it falls.
DROP_HEIGHT = 0.01
#: The Fig. 4 pool's reference for each relation: the figure's bowl, or the book where a bowl cannot show it.
RETRIEVAL_REFERENCE = {relation: "book" if relation == "on" else "bowl" for relation in RELATIONS}


class DecisionScorer(Protocol):
    """What the metrics need of a reward detector (`narrated.reward.detector.RewardDetector` has it)."""

    def score_boxes_batch(self, sentence: str, subject_boxes, object_boxes,
                          image_size: tuple[int, int]) -> np.ndarray: ...

    def threshold(self, sentence: str) -> float: ...


@dataclass(frozen=True)
class NearMissSet:
    """Clear positives and near misses of one split and seed (see the module docstring).

    Attributes:
        examples: the rows; ``labels`` 1 for a positive, 0 for a near miss; every sentence names the row's
            relation.
        distances: (N,) float32 settled region distance (m) of each row (0 for a positive).
        split: "seen" or "unseen".
        seed: the near-miss seed it was drawn with.
    """

    examples: BoxExamples
    distances: np.ndarray
    split: str
    seed: int

    def __len__(self) -> int:
        return len(self.examples)


@dataclass(frozen=True)
class SuccessDetection:
    """A detector's success decisions on near-miss set rows: `metrics.detection` and the false-success rate.

    Attributes:
        precision: accepted rows that are positives.
        recall: positives accepted.
        f1: their harmonic mean.
        false_success_rate: near misses accepted (NaN without near misses).
        counts: the confusion counts behind them.
    """

    precision: float
    recall: float
    f1: float
    false_success_rate: float
    counts: Detection


def _check(per_relation: int, seed: int) -> None:
    if per_relation < 2 or per_relation % 2:
        raise ValueError(f"per_relation must be an even number of at least 2, not {per_relation}")
    if not 0 <= seed < MAX_PROBE_SEEDS:
        raise ValueError(f"the near-miss seed must be in [0, {MAX_PROBE_SEEDS}) (narrated.seeds), not {seed}")


def _point(xy) -> BodyState:
    """A body state whose centre is the table point `xy` (all `region_distance` reads of the subject)."""
    position = (float(xy[0]), float(xy[1]), 0.0)
    return BodyState(position, position, position)


def _drop_points(reference: BodyState, relation: str, right: np.ndarray, forward: np.ndarray,
                 rng: np.random.Generator, clearance: float) -> list[np.ndarray]:
    """Candidate subject centres (x, y) whose region distance lies inside the band (less `BAND_SLACK`).

    For a directional relation only centres whose subject (of horizontal radius `clearance`) stands clear of
    the reference's footprint: put on the table there, it is neither in nor on it.
    """
    low, high = np.asarray(reference.aabb_min[:2]), np.asarray(reference.aabb_max[:2])
    centre, half = (low + high) / 2, (high - low) / 2
    radius = float(half.max()) + REACH
    angle = rng.uniform(-np.pi, np.pi, CANDIDATES)
    distance = radius * np.sqrt(rng.uniform(0.0, 1.0, CANDIDATES))
    points = centre + np.stack([distance * np.cos(angle), distance * np.sin(angle)], axis=1)
    kept = []
    for point in points:
        gap = region_distance(_point(point), reference, relation, right, forward)
        if not NEAR_BAND[0] + BAND_SLACK <= gap <= NEAR_BAND[1] - BAND_SLACK or not within(point, PLACEMENT_AREA):
            continue
        if relation in DIRECTIONAL and np.all(np.abs(point - centre) < half + clearance):
            continue
        kept.append(point)
    return kept


def _near_miss(renderer: PairRenderer, subject: AssetSpec, reference: AssetSpec, relation: str,
               rng: np.random.Generator, colors: tuple[str, str], attempts: int = 8):
    """Put `subject` just outside `relation` to `reference` (see the module docstring); render.

    Returns:
        ``(subject box, object box, true relations, settled region distance)``, or None when no try gave a
        visible pair in the band that the rule says is not in `relation`.
    """
    scene = renderer.scene
    right, forward = scene.camera.right, scene.camera.forward
    for _ in range(attempts):
        scene.clear()
        ref_xy = (rng.uniform(*PLACEMENT_AREA[0]) * 0.7, rng.uniform(*PLACEMENT_AREA[1]) * 0.7)
        ref = scene.add_object(reference.name, ref_xy, yaw=float(rng.uniform(-np.pi, np.pi)), color=colors[1])
        yaw = float(rng.uniform(-np.pi, np.pi))
        sub = scene.add_object(subject.name, (0.0, 0.0, 1.0), yaw=yaw, color=colors[0])  # out of the way
        size = scene.objects[sub].size
        points = _drop_points(scene.body_state(ref), relation, right, forward, rng, float(np.hypot(*size[:2])) / 2)
        if not points:
            continue
        xy = points[int(rng.integers(len(points)))]
        if relation in ("in", "on"):
            target = (float(xy[0]), float(xy[1]), float(scene.aabb(ref)[1][2]) + DROP_HEIGHT + size[2] / 2)
        else:
            target = (float(xy[0]), float(xy[1]))
        scene.place(sub, target, yaw)
        scene.settle()
        states = scene.body_state(sub), scene.body_state(ref)
        truth = scene.relations(sub, ref)
        gap = region_distance(*states, relation, right, forward)
        if relation in truth or not NEAR_BAND[0] <= gap <= NEAR_BAND[1]:
            continue
        if relation in DIRECTIONAL and truth & {"in", "on"}:
            continue
        view = scene.render()
        if sub not in view.boxes or ref not in view.boxes:
            continue
        return view.boxes[sub], view.boxes[ref], truth, gap
    return None


def _positive(renderer: PairRenderer, subject: AssetSpec, reference: AssetSpec, relation: str,
              rng: np.random.Generator, colors: tuple[str, str]):
    """A clear positive as Table 1's: ``(subject box, object box, true relations, region distance)`` or None."""
    rendered = renderer.render_pair(subject, reference, relation, rng, colors)
    camera = renderer.scene.camera
    if rendered is None or rule_robustness(*renderer.last_states, camera.right, camera.forward) < UNDECIDABLE:
        return None
    return (*rendered, region_distance(*renderer.last_states, relation, camera.right, camera.forward))


def build_near_miss(
    per_relation: int,
    seed: int,
    split: Split,
    relations: tuple[str, ...] = RELATIONS,
    image_size: tuple[int, int] = (128, 128),
    progress: bool = False,
) -> NearMissSet:
    """Render the near-miss set: `per_relation` rows per relation, half clear positives, half near misses.

    Args:
        per_relation: rows per relation (even): the first half positives, the second near misses.
        seed: near-miss seed in ``[0, MAX_PROBE_SEEDS)``; rows are drawn from
            ``default_rng(PROBE_SEED_BASE + NEAR_MISS_OFFSET + seed)``.
        split: "seen" or "unseen" assets.
        relations: which relations.
        image_size: (width, height).
        progress: show a progress bar.

    Raises:
        ValueError: an odd or too small `per_relation`, or a seed outside the near-miss range.
    """
    _check(per_relation, seed)
    rng = np.random.default_rng(PROBE_SEED_BASE + NEAR_MISS_OFFSET + seed)
    subjects = subjects_for(split)
    colors = list(COLORS)
    renderer = PairRenderer(image_size)
    rows, distances = [], []
    try:
        with bar(total=per_relation * len(relations), desc=f"near misses ({split})", disable=not progress,
                  leave=False) as counter:
            for relation in relations:
                references = references_for(relation, split)
                for index in range(per_relation):
                    positive = index < per_relation // 2
                    rendered = None
                    while rendered is None:
                        subject = subjects[int(rng.integers(len(subjects)))]
                        pool = [r for r in references if r.name != subject.name]
                        reference = pool[int(rng.integers(len(pool)))]
                        pair_colors = (colors[int(rng.integers(len(colors)))], colors[int(rng.integers(len(colors)))])
                        make = _positive if positive else _near_miss
                        rendered = make(renderer, subject, reference, relation, rng, pair_colors)
                    sentence = narrate(relation, (subject, pair_colors[0]), (reference, pair_colors[1]), rng)
                    rows.append((sentence, *rendered[:2], relation, float(positive), "|".join(sorted(rendered[2])),
                                 f"{subject.name}/{reference.name}"))
                    distances.append(rendered[3])
                    counter.update(1)
    finally:
        renderer.close()
    return NearMissSet(BoxExamples.from_rows(rows, image_size), np.array(distances, dtype=np.float32), split, seed)


def decision_margins(detector: DecisionScorer, examples: BoxExamples) -> np.ndarray:
    """Score - predicted threshold (N,) of every row under its own sentence: > 0 is a success.

    Rows are scored in one batch per distinct sentence.
    """
    margins = np.zeros(len(examples), dtype=np.float64)
    sentences = np.array(examples.sentences)
    for sentence in dict.fromkeys(examples.sentences):
        rows = np.flatnonzero(sentences == sentence)
        scores = detector.score_boxes_batch(sentence, examples.subject_boxes[rows], examples.object_boxes[rows],
                                            examples.image_size)
        margins[rows] = np.asarray(scores, dtype=np.float64) - detector.threshold(sentence)
    return margins


def _success(decisions: np.ndarray, labels: np.ndarray) -> SuccessDetection:
    counts = detection(decisions, labels)
    near_misses = counts.false_positives + counts.true_negatives
    rate = counts.false_positives / near_misses if near_misses else float("nan")
    return SuccessDetection(counts.precision, counts.recall, counts.f1, rate, counts)


def success_from_decisions(decisions, near_miss_set: NearMissSet) -> dict[str, SuccessDetection]:
    """Success detection of given binary decisions (N,) on the set's rows: per relation, and "overall"."""
    decisions = np.asarray(decisions, dtype=bool).ravel()
    examples = near_miss_set.examples
    if decisions.size != len(examples):
        raise ValueError(f"{decisions.size} decisions for {len(examples)} rows")
    labels = examples.labels > 0.5
    relations = np.array(examples.relations)
    table = {relation: _success(decisions[relations == relation], labels[relations == relation])
             for relation in dict.fromkeys(examples.relations)}
    table["overall"] = _success(decisions, labels)
    return table


def success_detection(detector: DecisionScorer, near_miss_set: NearMissSet) -> dict[str, SuccessDetection]:
    """The detector's success decisions (score > predicted threshold) on a near-miss set, per relation and
    "overall": precision, recall, F1 and the false-success rate on near misses."""
    return success_from_decisions(decision_margins(detector, near_miss_set.examples) > 0, near_miss_set)


def retrieval_examples(seed: int = 0, count: int = 75, relations: tuple[str, ...] = RELATIONS,
                       ) -> dict[str, BoxExamples]:
    """The Fig. 4 pool as one `BoxExamples` per relation: every render, the figure's sentence ("the orange is
    in the bowl"), label 1 where the rule says the relation holds. The reference is `RETRIEVAL_REFERENCE`'s."""
    pools = {reference: retrieval_pool(count, seed, reference)
             for reference in dict.fromkeys(RETRIEVAL_REFERENCE[r] for r in relations)}
    sets = {}
    for relation in relations:
        reference = RETRIEVAL_REFERENCE[relation]
        _images, boxes, truths = pools[reference]
        sentence = f"the orange is {relation} the {reference}"
        rows = [(sentence, pair[0], pair[1], relation, float(relation in truth), "|".join(sorted(truth)),
                 f"orange/{reference}") for pair, truth in zip(boxes, truths, strict=True)]
        sets[relation] = BoxExamples.from_rows(rows, (128, 128))
    return sets


def retrieval_precision(detector: DecisionScorer, seed: int = 0, k: int = 5, count: int = 75,
                        relations: tuple[str, ...] = RELATIONS) -> dict[str, float]:
    """Top-`k` precision on the Fig. 4 pool of `count` renders (seed 0: the figure's), per relation, ranked by
    score - predicted threshold (`retrieval_examples` for the pools and sentences)."""
    return {relation: top_k_precision(decision_margins(detector, examples), examples.labels, k)
            for relation, examples in retrieval_examples(seed, count, relations).items()}
