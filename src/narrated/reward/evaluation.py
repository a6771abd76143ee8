"""The paper's Table 1 protocol: per relation, images with half positives and half negatives, ground
truth from the simulator's geometric rule, rendered from seeds no training data uses.

Each image shows two assets of the split: for a relation's positives, the pair placed in that
relation; for its negatives, the same kinds of pair placed in another relation or at random nearby
(kept only if the rule says the relation does not hold) -- negatives as hard as the positives are easy
to confuse with them. The sentence is a narration-style utterance (`narrated.sim.narration.narrate`),
drawn with the image's own generator.

Configurations within `UNDECIDABLE` (1 cm) of a threshold of the simulator's rule are drawn again
(`rule_robustness`): a subject centred exactly on the bowl's inner wall, or 3.5 cm right of the other
object against the rule's 4 cm margin, is "in" / "right of" or not by millimetres that no 2D view
shows. The paper says only "50 positive / 50 negative per relation"; this is our reading of it.
Near-misses a centimetre or more from a threshold stay -- just behind or beside a container, on the
edge of a support, diagonal placements beside the axis ratio.
"""

from __future__ import annotations

import numpy as np

from narrated.config.choices import Split
from narrated.goals import RELATIONS
from narrated.progressbar import bar
from narrated.reward.scenes import BoxExamples, PairRenderer, negative_placements, references_for, subjects_for
from narrated.seeds import BENCHMARK_SEED_BASE
from narrated.sim import relations as rules
from narrated.sim.assets import COLORS
from narrated.sim.narration import narrate
from narrated.sim.placement import allowed_relations

#: Bumped whenever the images change (cache files carry it): 2 = undecidable configurations redrawn.
BENCHMARK_VERSION = 2
TABLE1_RELATIONS = ("in", "behind", "left of", "right of")
#: The paper's Table 1 (seen objects), for comparison.
PAPER_TABLE1 = {
    "Pretrained": {"in": 0.89, "behind": 0.43, "left of": 0.35, "right of": 0.35, "avg": 0.51},
    "RandomNeg": {"in": 0.50, "behind": 0.50, "left of": 0.50, "right of": 0.50, "avg": 0.50},
    "HardNeg": {"in": 0.95, "behind": 0.96, "left of": 0.88, "right of": 0.88, "avg": 0.92},
}


#: Configurations whose `rule_robustness` is below this (m) are not used in the benchmark.
UNDECIDABLE = 0.01


def _in_margin(subject, container) -> float:
    inner_x, inner_y, rim, round_ = container.container
    offset = subject.centre - np.asarray(container.base_position)
    cos, sin = np.cos(-container.yaw), np.sin(-container.yaw)
    local_x, local_y = cos * offset[0] - sin * offset[1], sin * offset[0] + cos * offset[1]
    footprint = inner_x - np.hypot(local_x, local_y) if round_ else min(inner_x - abs(local_x), inner_y - abs(local_y))
    base = container.base_position[2]
    low = subject.aabb_min[2]
    return float(min(footprint, low - (base - rules.IN_BELOW_BASE), base + rim - low))


def _on_margin(subject, support) -> float:
    centre, low, high = subject.centre, np.asarray(support.aabb_min), np.asarray(support.aabb_max)
    return float(min(centre[0] - low[0], high[0] - centre[0], centre[1] - low[1], high[1] - centre[1],
                     rules.ON_TOLERANCE - abs(subject.aabb_min[2] - high[2]), subject.aabb_min[2] - 0.005))


def rule_robustness(subject, reference, right, forward) -> float:
    """How far (m) a configuration is from changing any relation of the simulator's rule.

    Each relation is a conjunction of inequalities (`narrated.sim.relations`); its signed margin is
    the smallest of theirs (positive: holds), and the robustness is the smallest absolute margin of
    "in" (containers) or "on" (others) and, unless that clearly holds, of the four directional ones.
    """
    support = _in_margin(subject, reference) if reference.container is not None else _on_margin(subject, reference)
    if support > UNDECIDABLE:
        return abs(support)
    offset = subject.centre - reference.centre
    r, f = float(offset @ right), float(offset @ forward)
    directional = [
        min(sign * along - rules.MARGIN, abs(along) - rules.AXIS_RATIO * abs(across))
        for along, across in ((r, f), (f, r)) for sign in (-1, 1)
    ]
    return float(min(abs(support), *(abs(m) for m in directional)))


def _valid_placements(relation: str, reference) -> list[str]:
    allowed = allowed_relations(reference, subject_size=None)  # the rule decides afterwards, so no fit check
    return [p for p in negative_placements(relation) if p == "random" or p in allowed]


def build_benchmark(
    per_relation: int = 100,
    seed: int = 0,
    split: Split = "seen",
    relations: tuple[str, ...] = RELATIONS,
    image_size: tuple[int, int] = (128, 128),
    progress: bool = False,
) -> BoxExamples:
    """Render the benchmark images: `per_relation` per relation, half positive, half negative.

    Args:
        per_relation: images per relation (even).
        seed: benchmark seed; images are drawn from ``default_rng(BENCHMARK_SEED_BASE + seed)``.
        split: "seen" or "unseen" assets.
        relations: which relations.
        image_size: (width, height).
        progress: show a progress bar.
    """
    rng = np.random.default_rng(BENCHMARK_SEED_BASE + seed)
    subjects = subjects_for(split)
    colors = list(COLORS)
    renderer = PairRenderer(image_size)
    camera = renderer.scene.camera
    rows = []
    try:
        with bar(total=per_relation * len(relations), desc=f"benchmark ({split})", disable=not progress,
                  leave=False) as counter:
            for relation in relations:
                references = references_for(relation, split)
                for index in range(per_relation):
                    positive = index < per_relation // 2
                    while True:
                        subject = subjects[int(rng.integers(len(subjects)))]
                        pool = [r for r in references if r.name != subject.name]
                        reference = pool[int(rng.integers(len(pool)))]
                        if positive:
                            placement = relation
                        else:
                            options = _valid_placements(relation, reference)
                            placement = options[int(rng.integers(len(options)))]
                        pair_colors = (colors[int(rng.integers(len(colors)))], colors[int(rng.integers(len(colors)))])
                        rendered = renderer.render_pair(subject, reference, placement, rng, pair_colors)
                        if rendered is None or (relation in rendered[2]) != positive:
                            continue
                        if rule_robustness(*renderer.last_states, camera.right, camera.forward) < UNDECIDABLE:
                            continue
                        break
                    sentence = narrate(relation, (subject, pair_colors[0]), (reference, pair_colors[1]), rng)
                    rows.append((sentence, *rendered[:2], relation, float(positive), "|".join(sorted(rendered[2])),
                                 f"{subject.name}/{reference.name}"))
                    counter.update(1)
    finally:
        renderer.close()
    return BoxExamples.from_rows(rows, image_size)


def accuracy_by_relation(predictions: np.ndarray, examples: BoxExamples,
                         average_over: tuple[str, ...] = TABLE1_RELATIONS) -> dict[str, float]:
    """Accuracy of binary predictions per relation, and "avg" over `average_over` (those present)."""
    predictions = np.asarray(predictions, dtype=bool)
    truth = examples.labels > 0.5
    relations = np.array(examples.relations)
    table = {}
    for relation in dict.fromkeys(examples.relations):
        mask = relations == relation
        table[relation] = float((predictions[mask] == truth[mask]).mean())
    present = [table[r] for r in average_over if r in table]
    table["avg"] = float(np.mean(present)) if present else float("nan")
    return table
