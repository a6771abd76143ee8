"""Held-out narrated demonstrations for the reward-quality benchmark, performed in-process by the
scripted teacher so that every frame comes with the simulator's state.

Each `DemoTrack` is one demonstration of a video performed from a held-out scene seed
(`narrated.seeds.quality_video_seed`; no training data uses them): the subject and object boxes of every
frame in which both are visible (as the segmentation detector reports them to the reward), the
ground-truth distance of the subject to the narrated relation's region in each (`narrated.sim.progress`),
the relations the rule finds at its last frame, and the other objects of the scene at that frame (for
counterfactual sentences that name another object).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from narrated.config.choices import Split
from narrated.progressbar import bar
from narrated.seeds import quality_video_seed
from narrated.sim.progress import progress, region_distance
from narrated.sim.scene import TabletopScene
from narrated.sim.teacher import Teacher, TeacherConfig


@dataclass(frozen=True)
class SceneObject:
    """An object of a demonstration's scene: catalogue name, colour, label, its box and its true relations
    to the subject at the demonstration's last frame (the subject's relations *to it*)."""

    name: str
    color: str | None
    label: str
    box: tuple[float, float, float, float]
    relations_of_subject: tuple[str, ...]
    is_container: bool


@dataclass(frozen=True)
class DemoTrack:
    """One held-out demonstration, frame by frame.

    Attributes:
        video_seed: the scene seed of its video.
        index: its position in the video.
        utterance: the teacher's narration.
        relation: the narrated relation.
        subject: the moved object.
        reference: the reference object.
        frames: (T,) frame numbers in which both are visible.
        subject_boxes: (T, 4) pixel boxes.
        object_boxes: (T, 4) pixel boxes.
        distances: (T,) ground-truth region distance (m) of the subject to the relation's region.
        final_relations: what the rule says of the pair at the last frame.
        others: the other objects of the scene at the last frame.
        image_size: (width, height).
    """

    video_seed: int
    index: int
    utterance: str
    relation: str
    subject: SceneObject
    reference: SceneObject
    frames: np.ndarray
    subject_boxes: np.ndarray
    object_boxes: np.ndarray
    distances: np.ndarray
    final_relations: tuple[str, ...]
    others: tuple[SceneObject, ...] = field(default_factory=tuple)
    image_size: tuple[int, int] = (128, 128)

    @property
    def true_progress(self) -> np.ndarray:
        """Ground-truth progress per frame (`narrated.sim.progress.progress`)."""
        return progress(self.distances)

    @property
    def success(self) -> bool:
        """Whether the demonstration ends with its relation holding by the rule."""
        return self.relation in self.final_relations


class _Recorder:
    """Collects, frame by frame, what a `DemoTrack` needs of the live scene."""

    def __init__(self, scene: TabletopScene) -> None:
        self.scene = scene
        self.rows: dict[int, list] = {}

    def frame(self, frame, demo) -> None:
        scene = self.scene
        if demo.subject_id not in frame.boxes or demo.object_id not in frame.boxes:
            return
        states = scene.body_state(demo.subject_id), scene.body_state(demo.object_id)
        distance = region_distance(*states, demo.relation, scene.camera.right, scene.camera.forward) \
            if _applicable(demo.relation, states[1]) else float("nan")
        others = tuple(self._object(h, frame.boxes[h], demo.subject_id) for h in sorted(frame.boxes)
                       if h not in (demo.subject_id, demo.object_id) and h in scene.objects)
        self.rows.setdefault(demo.index, []).append(
            (frame.index, frame.boxes[demo.subject_id], frame.boxes[demo.object_id], distance,
             tuple(frame.gt_relations), others))

    def _object(self, handle: int, box, subject: int | None) -> SceneObject:
        obj = self.scene.objects[handle]
        relations = tuple(sorted(self.scene.relations(subject, handle))) if subject is not None else ()
        return SceneObject(obj.name, obj.color, obj.label, tuple(map(float, box)), relations, obj.spec.is_container)


def _applicable(relation: str, reference) -> bool:
    """Whether the rule can make `relation` hold at all with this reference ("in" needs a container)."""
    return not ((relation == "in" and reference.container is None) or (relation == "on" and reference.container))


def perform_tracks(video_seed: int, split: Split, image_size: tuple[int, int] = (128, 128),
                   teacher: TeacherConfig | None = None) -> list[DemoTrack]:
    """Perform one held-out video with the scripted teacher and return its demonstrations as tracks."""
    config = replace(teacher, split=split) if teacher is not None else TeacherConfig(split=split)
    with TabletopScene(image_size=image_size) as scene:
        performer = Teacher(scene, config)
        recorder = _Recorder(scene)
        last_boxes: dict[int, dict] = {}
        for frame in performer.perform(np.random.default_rng(video_seed)):
            demo = performer.demonstrations[frame.demo_index]
            recorder.frame(frame, demo)
            last_boxes[demo.index] = frame.boxes
        tracks = []
        for demo in performer.demonstrations:
            rows = recorder.rows.get(demo.index, [])
            if len(rows) < 2 or not np.isfinite(rows[0][3]):
                continue
            subject = recorder._object(demo.subject_id, rows[-1][1], None)
            reference = recorder._object(demo.object_id, rows[-1][2], None)
            tracks.append(DemoTrack(
                video_seed, demo.index, demo.utterance, demo.relation, subject, reference,
                np.array([r[0] for r in rows]), np.array([r[1] for r in rows], dtype=np.float64),
                np.array([r[2] for r in rows], dtype=np.float64), np.array([r[3] for r in rows]),
                rows[-1][4], rows[-1][5], image_size))
    return tracks


def held_out_tracks(videos: int, seed: int, split: Split, validation: bool = False,
                    image_size: tuple[int, int] = (128, 128), progress_bar: bool = False,
                    teacher: TeacherConfig | None = None) -> list[DemoTrack]:
    """The demonstrations of `videos` held-out videos of benchmark seed `seed` (test seeds, or the
    validation seeds where settings are chosen)."""
    tracks: list[DemoTrack] = []
    for video in bar(range(videos), desc=f"held-out videos ({split})", disable=not progress_bar, leave=False):
        tracks += perform_tracks(quality_video_seed(seed, video, validation), split, image_size, teacher)
    return tracks


def tracks_to_json(tracks: list[DemoTrack]) -> list[dict]:
    """JSON-able records of tracks (arrays as lists), read back by `tracks_from_json`."""
    records = []
    for track in tracks:
        record = asdict(track)
        for key in ("frames", "subject_boxes", "object_boxes", "distances"):
            record[key] = np.asarray(getattr(track, key)).tolist()
        records.append(record)
    return records


def _scene_object(record: dict) -> SceneObject:
    return SceneObject(**(record | {"box": tuple(record["box"]),
                                    "relations_of_subject": tuple(record["relations_of_subject"])}))


def tracks_from_json(records: list[dict]) -> list[DemoTrack]:
    """The tracks `tracks_to_json` wrote."""
    return [DemoTrack(
        record["video_seed"], record["index"], record["utterance"], record["relation"],
        _scene_object(record["subject"]), _scene_object(record["reference"]), np.array(record["frames"]),
        np.array(record["subject_boxes"], dtype=np.float64), np.array(record["object_boxes"], dtype=np.float64),
        np.array(record["distances"], dtype=np.float64), tuple(record["final_relations"]),
        tuple(_scene_object(o) for o in record["others"]), tuple(record["image_size"]))
        for record in records]
