"""Analysis-by-synthesis goals: picture where the subject should be, using only the reward detector.

For an episode's sentence and container pose, `GoalSynthesizer` imports the two objects into its own
robot-free Bullet scene (the paper's "retrieve 3D models and import them in a physics simulator"),
samples `samples` physically plausible placements of the subject around the container, renders each
with the scene's default camera (the detector's), scores the (subject box, container box) pairs with
the relation module in one batch (identities are known, so only the relation matters), and keeps the
best placement's centre as the goal. Goals are cached per episode. The candidate points are drawn
with `narrated.sim.placement`.

Plausible placements, the subject upright (as the gripper holds it), by the sentence's relation:

* "in": half of the centres uniform in a disc of `radius` around the container, half uniform over its
  opening. A placement whose centre lies `INSIDE_MARGIN` inside the container's inner footprint rests
  on the container's floor (an object wider than the opening leans on a wall but still counts as in,
  as the drop tests show); one whose footprint lies wholly outside the outer footprint rests on the
  table; one that would straddle a wall is discarded.
* "on": half uniform over the support's top (resting on it), half in the disc (on the table).
* the directional relations: uniform in a disc of `directional_radius` around the reference, on the
  table, wholly outside the reference's footprint.

The detector only sees the relation through the boxes, so every relation is synthesized the same way:
one batched call scores all the visible placements, and the goal is the accepted placement nearest
the consensus (centroid) of the accepted ones (`choose`).
"""

from __future__ import annotations

import math

import numpy as np

from narrated.errors import check_arguments
from narrated.seeds import SYNTHESIS_STREAM
from narrated.sim.placement import disc_xy, footprint_corners, outside_footprint, over_top_xy

#: A subject whose centre is this far inside the container's inner wall rests on its floor (m).
INSIDE_MARGIN = 0.005
SELECTIONS = ("consensus", "argmax")


class GoalSynthesizer:
    """Analysis-by-synthesis goal positions for `PlaceObjectEnv` episodes.

    Args:
        scorer: a `narrated.policy.rewards.RelationScorer`.
        samples: placements tried per episode.
        radius: sampling disc radius around the container centre (m).
        render_size: side of the square renders (pixels); the default camera's geometry.
        cache_size: episodes whose goals are kept.
        select: "consensus" or "argmax" (see the module docstring).
        directional_radius: sampling disc radius around the reference for the directional relations (m).
    """

    def __init__(self, scorer, samples: int = 32, radius: float = 0.08, render_size: int = 64,
                 cache_size: int = 4096, select: str = "consensus", directional_radius: float = 0.16) -> None:
        if select not in SELECTIONS:
            raise ValueError(f"select must be one of {SELECTIONS}, got {select!r}")
        check_arguments({"samples": "synthesis_samples"}, samples=samples)  # refused before anything is drawn
        self.scorer, self.samples, self.radius, self.render_size = scorer, samples, radius, render_size
        self.select, self.directional_radius = select, directional_radius
        self.cache_size = cache_size
        self._cache: dict[tuple, np.ndarray] = {}
        self._scene = None
        self._bodies: dict[str, int] = {}

    def goal(self, episode) -> np.ndarray:
        """The synthesized goal (subject centre, world m) of an episode; cached."""
        key = (episode.seed, episode.task, episode.container_xy, episode.container_yaw)
        if key not in self._cache:
            if len(self._cache) >= self.cache_size:
                self._cache.pop(next(iter(self._cache)))
            centres, scores = self.placements(episode)
            self._cache[key] = centres[self.choose(episode.task.sentence, centres, scores)]
        return self._cache[key].copy()

    def choose(self, sentence: str, centres: np.ndarray, scores: np.ndarray) -> int:
        """The index of the goal among placements `centres` (M, 3) with relation `scores` (M,)."""
        if self.select == "argmax":
            return int(np.argmax(scores))
        threshold = getattr(self.scorer, "threshold", None)
        accepted = scores > threshold(sentence) if threshold is not None else np.zeros(len(scores), bool)
        if not accepted.any():
            accepted = scores >= np.quantile(scores, 0.75)
        centroid = centres[accepted].mean(axis=0)
        distance = np.where(accepted, np.linalg.norm(centres - centroid, axis=1), np.inf)
        return int(np.argmin(distance))

    def placements(self, episode) -> tuple[np.ndarray, np.ndarray]:
        """The plausible placements (M, 3) tried for an episode and their relation scores (M,)."""
        scene = self._ensure_scene()
        task = episode.task
        container = self._body(task.container)
        subject = self._body(task.subject)
        for handle in self._bodies.values():
            scene.place(handle, (5.0 + handle, 5.0, 0.5))
        scene.place(container, episode.container_xy, episode.container_yaw)
        candidates = self._sample(scene, episode, subject, container)
        subject_boxes, object_boxes, centres = [], [], []
        for position in candidates:
            scene.place(subject, tuple(position), 0.0)
            view = scene.render(segmentation=True)
            if subject in view.boxes and container in view.boxes:
                subject_boxes.append(view.boxes[subject])
                object_boxes.append(view.boxes[container])
                centres.append(scene.centre(subject))
        if not centres:
            raise RuntimeError(f"no plausible placement of {task.subject} is visible (episode {episode.seed})")
        size = (self.render_size, self.render_size)
        scores = self.scorer.score_boxes_batch(
            task.sentence, np.asarray(subject_boxes, float), np.asarray(object_boxes, float), size
        )
        return np.asarray(centres), np.asarray(scores, dtype=float)

    def _sample(self, scene, episode, subject: int, reference: int) -> list[np.ndarray]:
        scene.place(subject, (0.0, 0.0, 1.0), 0.0)
        low, high = scene.aabb(subject)
        half = (high - low) / 2
        rng = np.random.default_rng([episode.seed, SYNTHESIS_STREAM])
        relation = episode.task.relation
        if relation == "in":
            return self._sample_in(scene, episode, reference, rng, half)
        ref_low, ref_high = scene.aabb(reference)
        middle = (ref_low[:2] + ref_high[:2]) / 2
        if relation == "on":
            around = self.samples // 2
            top = over_top_xy(ref_low, ref_high, rng.uniform(-1, 1, (self.samples - around, 2)) * 0.8)
            on_top = [np.array([*xy, ref_high[2] + half[2] + 0.0005]) for xy in top]
            return on_top + outside_footprint(disc_xy(rng, middle, self.radius, around), half, ref_low, ref_high)
        return outside_footprint(disc_xy(rng, middle, self.directional_radius, self.samples), half, ref_low, ref_high)

    def _sample_in(self, scene, episode, container: int, rng, half) -> list[np.ndarray]:
        from narrated.sim.assets import WALL_THICKNESS, asset

        spec = asset(episode.task.container)
        inner_x, inner_y, _ = spec.dims
        round_ = spec.primitive == "ring"
        around = self.samples // 2
        cx, cy = episode.container_xy
        centres = list(disc_xy(rng, (cx, cy), self.radius, around))
        # the other half over the container's opening, or almost none would rest inside it
        yaw = episode.container_yaw
        for lx, ly in rng.uniform(-1, 1, (self.samples - around, 2)) * (inner_x, inner_y):
            centres.append(np.array([cx + math.cos(yaw) * lx - math.sin(yaw) * ly,
                                     cy + math.sin(yaw) * lx + math.cos(yaw) * ly]))
        cos, sin = math.cos(-yaw), math.sin(-yaw)
        floor_z = scene.pose(container)[0][2] + WALL_THICKNESS
        corners = footprint_corners(half)
        positions = []
        for centre in centres:
            offsets = centre + corners - (cx, cy)
            local = np.c_[cos * offsets[:, 0] - sin * offsets[:, 1], sin * offsets[:, 0] + cos * offsets[:, 1]]
            middle = local.mean(axis=0)
            if round_:
                inside = np.hypot(*middle) <= inner_x - INSIDE_MARGIN
                outside = np.hypot(local[:, 0], local[:, 1]) > inner_x + WALL_THICKNESS
            else:
                inside = abs(middle[0]) <= inner_x - INSIDE_MARGIN and abs(middle[1]) <= inner_y - INSIDE_MARGIN
                outer = (inner_x + WALL_THICKNESS, inner_y + WALL_THICKNESS)
                outside = (np.abs(local[:, 0]) > outer[0]) | (np.abs(local[:, 1]) > outer[1])
            if inside:
                positions.append(np.array([*centre, floor_z + half[2] + 0.0005]))
            elif outside.all():
                positions.append(np.array([*centre, half[2] + 0.0005]))
        return positions

    def _ensure_scene(self):
        if self._scene is None:
            from narrated.sim import TabletopScene

            self._scene = TabletopScene(image_size=(self.render_size, self.render_size), with_robot=False)
        return self._scene

    def _body(self, name: str) -> int:
        if name not in self._bodies:
            self._bodies[name] = self._scene.add_object(name, (5.0, 5.0 + len(self._bodies), 0.5))
            self._scene.set_static(self._bodies[name])
        return self._bodies[name]

