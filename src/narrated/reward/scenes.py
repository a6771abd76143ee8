"""Two-object still images rendered in the simulator, as box examples for the relation module.

`BoxExamples` is the one container of (sentence, subject box, object box) rows that every stage of
reward learning passes around: the static pretraining set, hard-negative pairs from demonstrations,
and the benchmark images. `PairRenderer` puts a pair of catalogue assets on the table in a requested
relation (placements from `narrated.sim.placement`, as the scripted teacher's), checks the ground-truth rule
and renders the boxes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrated.atomic import atomic_path
from narrated.goals import RELATIONS
from narrated.sim.assets import AssetSpec, catalogue
from narrated.sim.placement import ON_SPREAD, beside_xy, into_xy, over_top_xy, within

#: Table area (x, y; m) where pairs are placed: well inside the camera's view.
PLACEMENT_AREA = ((-0.12, 0.12), (-0.16, 0.16))


@dataclass
class BoxExamples:
    """Rows of (sentence, subject box, object box) in images of one size, with what is known of them.

    Attributes:
        sentences: one sentence per row.
        subject_boxes: (N, 4) float32 pixel boxes.
        object_boxes: (N, 4) float32 pixel boxes.
        image_size: (width, height) of every image.
        relations: the relation each sentence names.
        labels: 1 if the sentence is true of the boxes, 0 if not, -1 unknown (float32 (N,)).
        true_relations: the ground-truth relations of each image, joined by "|" ("" for none).
        pairs: "subject/object" asset names of each row.
    """

    sentences: list[str]
    subject_boxes: np.ndarray
    object_boxes: np.ndarray
    image_size: tuple[int, int]
    relations: list[str]
    labels: np.ndarray
    true_relations: list[str] = field(default_factory=list)
    pairs: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.sentences)

    @classmethod
    def from_rows(cls, rows: list[tuple], image_size: tuple[int, int]) -> BoxExamples:
        """Examples from rows of (sentence, subject box, object box, relation, label, true relations, pair)."""
        return cls(
            sentences=[r[0] for r in rows],
            subject_boxes=np.array([r[1] for r in rows], dtype=np.float32).reshape(-1, 4),
            object_boxes=np.array([r[2] for r in rows], dtype=np.float32).reshape(-1, 4),
            image_size=tuple(image_size),
            relations=[r[3] for r in rows],
            labels=np.array([r[4] for r in rows], dtype=np.float32),
            true_relations=[r[5] for r in rows],
            pairs=[r[6] for r in rows],
        )

    def subset(self, index) -> BoxExamples:
        """The rows at `index` (a boolean mask or integer indices)."""
        index = np.flatnonzero(index) if np.asarray(index).dtype == bool else np.asarray(index, dtype=int)
        pick = list(index)
        return BoxExamples(
            [self.sentences[i] for i in pick],
            self.subject_boxes[index],
            self.object_boxes[index],
            self.image_size,
            [self.relations[i] for i in pick],
            self.labels[index],
            [self.true_relations[i] for i in pick] if self.true_relations else [],
            [self.pairs[i] for i in pick] if self.pairs else [],
        )

    def save(self, path: str | Path) -> None:
        """Write to an ``.npz`` file (strings as unicode arrays: loadable without pickle)."""
        with atomic_path(path) as tmp, open(tmp, "wb") as handle:
            np.savez_compressed(
                handle,
                sentences=np.array(self.sentences, dtype=str),
                subject_boxes=self.subject_boxes,
                object_boxes=self.object_boxes,
                image_size=np.array(self.image_size),
                relations=np.array(self.relations, dtype=str),
                labels=self.labels,
                true_relations=np.array(self.true_relations, dtype=str),
                pairs=np.array(self.pairs, dtype=str),
            )

    @classmethod
    def load(cls, path: str | Path) -> BoxExamples:
        with np.load(path, allow_pickle=False) as data:
            return cls(
                data["sentences"].tolist(),
                data["subject_boxes"],
                data["object_boxes"],
                tuple(int(v) for v in data["image_size"]),
                data["relations"].tolist(),
                data["labels"],
                data["true_relations"].tolist(),
                data["pairs"].tolist(),
            )


def references_for(relation: str, split: str) -> list[AssetSpec]:
    """Reference assets a relation can be shown with: containers for "in", flat tops for "on"
    (the seen book when the split has none), any asset for the directional relations."""
    if relation == "in":
        return catalogue("container", split)
    if relation == "on":
        return [a for a in catalogue("object", split) if a.flat_top] or [a for a in catalogue("object") if a.flat_top]
    return [a for a in catalogue(None, split) if a.name != "book" or split == "seen"]


def subjects_for(split: str) -> list[AssetSpec]:
    """Movable subject assets of a split (the book only supports)."""
    return [a for a in catalogue("object", split) if not a.flat_top]


class PairRenderer:
    """Renders two assets in a chosen configuration and returns their boxes.

    Args:
        image_size: (width, height) of the renders. Every random draw is the caller's: it passes its own
            generator to `render_pair`.
    """

    def __init__(self, image_size: tuple[int, int] = (128, 128)) -> None:
        from narrated.sim.scene import TabletopScene

        self.scene = TabletopScene(image_size=image_size, with_robot=False)
        self.image_size = image_size
        #: The RGB image of the last successful `render_pair` (for figures).
        self.last_rgb = None
        #: The (subject, reference) `narrated.sim.relations.BodyState` of the last successful `render_pair`.
        self.last_states = None

    def close(self) -> None:
        self.scene.close()

    def render_pair(
        self,
        subject: AssetSpec,
        reference: AssetSpec,
        placement: str,
        rng: np.random.Generator,
        colors: tuple[str, str],
        distance: tuple[float, float] = (0.07, 0.15),
        attempts: int = 8,
    ):
        """Put `subject` in `placement` (a relation, or "random") to `reference`; render.

        Returns:
            ``(subject_box, object_box, true relations)`` or None when no try gave a visible pair that
            holds `placement` by the ground-truth rule.
        """
        scene = self.scene
        for _ in range(attempts):
            scene.clear()
            ref_xy = (rng.uniform(*PLACEMENT_AREA[0]) * 0.7, rng.uniform(*PLACEMENT_AREA[1]) * 0.7)
            ref = scene.add_object(reference.name, ref_xy, yaw=float(rng.uniform(-np.pi, np.pi)), color=colors[1])
            target = self._target(ref, reference, placement, rng, distance)
            if target is None:
                continue
            sub = scene.add_object(subject.name, target, yaw=float(rng.uniform(-np.pi, np.pi)), color=colors[0])
            scene.settle()
            truth = scene.relations(sub, ref)
            if placement != "random" and placement not in truth:
                continue
            view = scene.render()
            if sub not in view.boxes or ref not in view.boxes:
                continue
            self.last_rgb = view.rgb
            self.last_states = (scene.body_state(sub), scene.body_state(ref))
            return view.boxes[sub], view.boxes[ref], truth
        return None

    def _target(self, ref: int, spec: AssetSpec, placement: str, rng: np.random.Generator, distance):
        """Where to drop the subject for `placement`: (x, y, z) over the reference for "in" / "on", else (x, y)
        on the table, or None when that is off `PLACEMENT_AREA`."""
        scene = self.scene
        low, high = scene.aabb(ref)
        centre = (low + high) / 2
        if placement == "in":
            xy = into_xy(scene.pose(ref)[0][:2], spec, rng)
            return (xy[0], xy[1], high[2] + 0.04)
        if placement == "on":
            xy = over_top_xy(low, high, rng.uniform(-ON_SPREAD, ON_SPREAD, 2))
            return (xy[0], xy[1], high[2] + 0.035)
        if placement == "random":
            angle, radius = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, distance[1])
            xy = centre[:2] + radius * np.array([np.cos(angle), np.sin(angle)])
        else:
            xy = beside_xy(centre[:2], placement, scene.camera.right, scene.camera.forward, rng, distance, 0.35)
        if not within(xy, PLACEMENT_AREA):
            return None
        return (float(xy[0]), float(xy[1]))


def negative_placements(relation: str) -> tuple[str, ...]:
    """Configurations that show a pair *not* in `relation` (checked against the rule afterwards)."""
    others = tuple(r for r in RELATIONS if r != relation)
    return (*others, "random")
