"""LeRobot datasets (codebase version v3.0): write a narrated-demonstration dataset as one, read one back.

v3.0 is the on-disk version that `LeRobotDataset` of the standalone ``lerobot-dataset`` package (0.4.4,
the release for Python 3.11) reads: it refuses v2.x folders. Layout written by `write_lerobot`::

    meta/info.json        codebase_version "v3.0", fps, features, totals, path templates; "narrated": provenance
    meta/stats.json       min / max / mean / std / count of every numeric feature (images per channel, in [0, 1])
    meta/tasks.parquet    the narrated sentences (a pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet    one row per episode (= one demonstration)
    data/chunk-CCC/file-FFF.parquet             the frames of one source video's demonstrations
    videos/observation.images.camera/chunk-CCC/file-FFF.mp4   that video, its H.264 stream copied (no audio)

One NVD video becomes one data file and one video file (file ``k`` of ``chunk-(k // 1000)``); each of its
demonstrations (narration segment, `narrated.demos.segment`) is one episode whose task is the sentence,
located in the shared mp4 by ``videos/<key>/from_timestamp``, as LeRobot concatenates episodes. Frames
are not re-encoded, so a decoded frame equals the source's. The mapping of every column is in
docs/datasets.md.

`read_lerobot` checks a LeRobot folder (version, tasks, videos) and raises `LeRobotError` with one line
saying what is wrong; `narrated ingest FOLDER` turns one into an NVD dataset (`ingest_lerobot`).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from narrated.demos.format import GRIPPER_COLUMNS, DatasetError, NVDDataset

CODEBASE_VERSION = "v3.0"
VIDEO_KEY = "observation.images.camera"
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
GRIPPER_NAMES = ("gripper.x", "gripper.y", "gripper.z", "gripper.opening")
ACTION_NAMES = ("target.x", "target.y", "target.z", "gripper.closed")
POSE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw")
BOX_NAMES = ("box_x1", "box_y1", "box_x2", "box_y2", "visible")
GOAL_COLUMNS = ("goal.subject", "goal.relation", "goal.object")


class LeRobotError(DatasetError):
    """A LeRobot dataset cannot be written or read; the message says what is wrong and what to do."""


@dataclass(frozen=True)
class Contents:
    """What one NVD dataset can give a LeRobot dataset.

    Attributes:
        gripper: frames have ``gripper_state`` and ``gripper_command`` (format 2, simulated).
        poses: frames have ``gt_poses`` (simulated ground truth).
        relations: frames have ``gt_relations`` (simulated ground truth).
        slots: object slots of the state (the most objects any video lists).
        lacking: what the dataset lacks, said to the user.
    """

    gripper: bool
    poses: bool
    relations: bool
    slots: int
    lacking: tuple[str, ...]


def contents(dataset: NVDDataset) -> Contents:
    """What `dataset` holds of what a LeRobot export carries, and what it lacks."""
    names = set(dataset.frames().column_names)
    gripper = set(GRIPPER_COLUMNS) <= names
    slots = max((len(e.get("objects") or []) for e in dataset.episodes), default=0)
    lacking = []
    if not gripper:
        version = dataset.info.get("format_version")
        why = (f"dataset format {version}; regenerate with this `narrated generate` for them"
               if dataset.info.get("has_ground_truth") else "an ingested video records no robot")
        lacking.append(f"gripper_state and gripper_command ({why}): no gripper in observation.state and no action")
    if "gt_poses" not in names:
        lacking.append("object poses (no simulator ground truth): observation.state has boxes only")
    if slots == 0:
        lacking.append("objects (none listed in meta/episodes.jsonl): no object slots in observation.state")
    return Contents(gripper, "gt_poses" in names, "gt_relations" in names, slots, tuple(lacking))


def state_names(found: Contents) -> list[str]:
    """Names of the ``observation.state`` dimensions: gripper, then per object slot its pose and box."""
    names = list(GRIPPER_NAMES) if found.gripper else []
    for slot in range(found.slots):
        names += [f"object{slot}.{n}" for n in (POSE_NAMES if found.poses else ())]
        names += [f"object{slot}.{n}" for n in BOX_NAMES]
    return names


# ---------------------------------------------------------------------------------------------- writing


def write_lerobot(dataset: NVDDataset, root: Path, keyframe_interval: int | None = None) -> dict[str, Any]:
    """Write `dataset` as a LeRobot v3.0 dataset into the (empty) folder `root`.

    Args:
        dataset: the NVD dataset.
        root: the folder to fill.
        keyframe_interval: None: copy the H.264 streams as they are (frames exact); N: re-encode them
            with a keyframe every N frames (LeRobot's own encoder uses 2), for faster random access.

    Returns:
        A summary: ``episodes``, ``frames``, ``tasks``, ``videos``, ``lacking``, ``unparsed``.

    Raises:
        LeRobotError: the dataset cannot be represented (a frame rate that is not a whole number).
    """
    fps = dataset.fps
    if abs(fps - round(fps)) > 1e-6:
        raise LeRobotError(f"{dataset.root} has {fps:g} frames per second; LeRobot stores a whole-number fps: "
                           "re-encode the videos at an integer rate and re-ingest them")
    found = contents(dataset)
    tasks: dict[str, int] = {}
    episodes: list[dict[str, Any]] = []
    stats = _Stats()
    total = 0
    for file_number, vid in enumerate(dataset.video_ids):
        chunk, file = divmod(file_number, CHUNKS_SIZE)
        table, rows = _video_rows(dataset, vid, found, tasks, len(episodes), total)
        _write_parquet(root / DATA_PATH.format(chunk_index=chunk, file_index=file), table)
        video = root / VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=chunk, file_index=file)
        _copy_video_stream(dataset.video_path(vid), video, keyframe_interval)
        stats.add_table(table)
        stats.add_frames(dataset.read_frames(vid), {f for row in rows for f in range(*row["_span"])})
        for row in rows:
            row.update({"data/chunk_index": chunk, "data/file_index": file,
                        f"videos/{VIDEO_KEY}/chunk_index": chunk, f"videos/{VIDEO_KEY}/file_index": file})
        episodes += rows
        total += table.num_rows
    if not episodes:
        raise LeRobotError(f"{dataset.root} has no narrated demonstration to export; check its narration/*.vtt")
    _write_episodes(root, episodes)
    _write_tasks(root, tasks)
    features = _features(dataset, found, dataset.video_path(dataset.video_ids[0]))
    (root / "meta" / "stats.json").write_text(json.dumps(stats.result(features), indent=2))
    info = _info(dataset, found, features, len(episodes), total, len(tasks))
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    return {"episodes": len(episodes), "frames": total, "tasks": len(tasks), "videos": len(dataset.video_ids),
            "lacking": list(found.lacking), "unparsed": sum(e["narrated/goal_relation"] is None for e in episodes)}


def _video_rows(dataset: NVDDataset, vid: str, found: Contents, tasks: dict[str, int], first_episode: int,
                first_index: int):
    """The data table of one video's demonstrations and their episode rows."""
    import pyarrow as pa

    from narrated.demos.segment import segment

    frames = dataset.video_frames(vid).to_pylist()
    record = dataset.episode(vid)
    objects = sorted(o["object_id"] for o in record.get("objects") or [])
    labels = {o["object_id"]: o.get("label", o.get("name", "")) for o in record.get("objects") or []}
    columns: dict[str, list] = {}
    rows = []
    fps = dataset.fps
    segments = segment(dataset.narration(vid), len(frames), fps)
    truth = record.get("gt_demos") or []
    truth = truth if len(truth) == len(segments) else []  # ground truth per demonstration, if it lines up
    for seg in segments:
        episode_index = first_episode + len(rows)
        task_index = tasks.setdefault(seg.utterance, len(tasks))
        goal = _goal(seg.utterance)
        span = range(seg.start_frame, seg.end_frame)
        start = first_index + sum(len(range(*r["_span"])) for r in rows)
        for offset, frame in enumerate(span):
            row = _frame_row(frames, frame, objects, found)
            row.update({"timestamp": offset / fps, "frame_index": offset, "episode_index": episode_index,
                        "index": start + offset, "task_index": task_index})
            row.update(dict(zip(GOAL_COLUMNS, goal or ("", "", ""), strict=True)))
            for key, value in row.items():
                columns.setdefault(key, []).append(value)
        demo = truth[len(rows)] if truth else None
        rows.append({
            "episode_index": episode_index, "tasks": [seg.utterance], "length": len(span),
            "dataset_from_index": start, "dataset_to_index": start + len(span),
            f"videos/{VIDEO_KEY}/from_timestamp": seg.start_frame / fps,
            f"videos/{VIDEO_KEY}/to_timestamp": seg.end_frame / fps,
            "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
            "narrated/video_id": vid, "narrated/start_frame": seg.start_frame, "narrated/end_frame": seg.end_frame,
            "narrated/goal_subject": goal[0] if goal else None, "narrated/goal_relation": goal[1] if goal else None,
            "narrated/goal_object": goal[2] if goal else None,
            "narrated/object_ids": objects, "narrated/object_labels": [labels[h] for h in objects],
            "narrated/gt_success": None if demo is None else bool(demo.get("success")),
            "_span": (seg.start_frame, seg.end_frame),
        })
    return pa.table(_arrow_columns(columns, found)), rows


def _goal(utterance: str) -> tuple[str, str, str] | None:
    from narrated.language import ParseError, parse_goal

    try:
        goal = parse_goal(utterance)
    except ParseError:
        return None
    return goal.subject, goal.relation, goal.object


def _frame_row(frames: list[dict], frame: int, objects: list[int], found: Contents) -> dict[str, Any]:
    """The state, action and ground-truth columns of one source frame."""
    from narrated.goals import RELATIONS

    row: dict[str, Any] = {}
    this = frames[frame]
    state: list[float] = list(this["gripper_state"]) if found.gripper else []
    poses = {p["object_id"]: p for p in this.get("gt_poses") or []}
    boxes = {b["object_id"]: b for b in this.get("boxes") or []}
    for slot in range(found.slots):
        handle = objects[slot] if slot < len(objects) else None
        if found.poses:
            pose = poses.get(handle)
            state += [pose[k] for k in POSE_NAMES] if pose else [0.0] * len(POSE_NAMES)
        box = boxes.get(handle)
        state += [box["x1"], box["y1"], box["x2"], box["y2"], 1.0] if box else [0.0] * len(BOX_NAMES)
    if state:
        row["observation.state"] = state
    if found.gripper:  # the command that takes this frame to the next one (the last frame holds its own)
        row["action"] = list(frames[min(frame + 1, len(frames) - 1)]["gripper_command"])
    if found.relations:
        true = set(this.get("gt_relations") or [])
        row["gt.relations"] = [float(r in true) for r in RELATIONS]
        row["gt.demo_index"] = int(this.get("gt_demo_index", -1))
    return row


def _arrow_columns(columns: dict[str, list], found: Contents) -> dict[str, Any]:
    import pyarrow as pa

    types = {"timestamp": pa.float32(), "frame_index": pa.int64(), "episode_index": pa.int64(),
             "index": pa.int64(), "task_index": pa.int64(), "gt.demo_index": pa.int64(),
             **{name: pa.string() for name in GOAL_COLUMNS}}
    out = {}
    for key, values in columns.items():
        if key in types:
            out[key] = pa.array(values, types[key])
        else:  # fixed-length float vectors (datasets' Sequence with a length)
            out[key] = pa.array(values, pa.list_(pa.float32(), len(values[0])))
    return out


def _copy_video_stream(source: Path, target: Path, keyframe_interval: int | None = None) -> None:
    """Copy the video stream of `source` into a new mp4 (audio dropped): as it is, or re-encoded to H.264
    with a keyframe every `keyframe_interval` frames (faster random access, no longer pixel-exact)."""
    import imageio_ffmpeg

    target.parent.mkdir(parents=True, exist_ok=True)
    codec = ["-c", "copy"] if keyframe_interval is None else [
        "-c:v", "libx264", "-g", str(keyframe_interval), "-crf", "18", "-preset", "veryfast", "-pix_fmt", "yuv420p"]
    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(source), "-map", "0:v:0",
               *codec, "-an", str(target)]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        detail = result.stderr.strip().splitlines()[-1] if result.stderr.strip() else f"exit {result.returncode}"
        raise LeRobotError(f"{source}: its video stream cannot be copied ({detail}); regenerate the video")


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def _write_episodes(root: Path, episodes: list[dict[str, Any]]) -> None:
    import pyarrow as pa

    rows = [{k: v for k, v in row.items() if not k.startswith("_")} for row in episodes]
    types = {"tasks": pa.list_(pa.string()), "narrated/object_ids": pa.list_(pa.int64()),
             "narrated/object_labels": pa.list_(pa.string()), "narrated/gt_success": pa.bool_()}
    columns = {}
    for key in rows[0]:
        values = [row[key] for row in rows]
        if key in types:
            columns[key] = pa.array(values, types[key])
        elif key.startswith("narrated/") and isinstance(next((v for v in values if v is not None), ""), str):
            columns[key] = pa.array(values, pa.string())
        elif key.endswith("timestamp"):
            columns[key] = pa.array(values, pa.float64())
        else:
            columns[key] = pa.array(values, pa.int64())
    _write_parquet(root / EPISODES_PATH, pa.table(columns))


def _write_tasks(root: Path, tasks: dict[str, int]) -> None:
    try:
        import pandas as pd
    except ImportError as error:
        raise LeRobotError("writing a LeRobot dataset needs pandas: pip install 'narrated[export]'") from error
    frame = pd.DataFrame({"task_index": list(tasks.values())}, index=list(tasks))
    path = root / "meta" / "tasks.parquet"
    path.parent.mkdir(parents=True, exist_ok=True)
    frame.to_parquet(path)


def _features(dataset: NVDDataset, found: Contents, sample_video: Path) -> dict[str, dict]:
    from narrated.goals import RELATIONS

    width, height = (int(v) for v in dataset.info.get("image_size", (0, 0)))
    video_info = _video_info(sample_video, dataset.fps)
    features: dict[str, dict] = {
        VIDEO_KEY: {"dtype": "video", "shape": [video_info["video.height"], video_info["video.width"], 3],
                    "names": ["height", "width", "channels"], "info": video_info},
    }
    if width and (width, height) != (video_info["video.width"], video_info["video.height"]):
        raise LeRobotError(f"{sample_video} is {video_info['video.width']}x{video_info['video.height']} but "
                           f"{dataset.root}/meta/info.json says {width}x{height}; regenerate the dataset")
    names = state_names(found)
    if names:
        features["observation.state"] = {"dtype": "float32", "shape": [len(names)], "names": names}
    if found.gripper:
        features["action"] = {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": list(ACTION_NAMES)}
    features.update({name: {"dtype": "string", "shape": [1], "names": None} for name in GOAL_COLUMNS})
    if found.relations:
        features["gt.relations"] = {"dtype": "float32", "shape": [len(RELATIONS)], "names": list(RELATIONS)}
        features["gt.demo_index"] = {"dtype": "int64", "shape": [1], "names": None}
    features.update({
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    })
    return features


def _video_info(path: Path, fps: float) -> dict[str, Any]:
    """The ``info`` of a video feature, as LeRobot records it, probed with PyAV."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return {"video.height": stream.codec_context.height, "video.width": stream.codec_context.width,
                "video.codec": stream.codec_context.name, "video.pix_fmt": stream.codec_context.pix_fmt,
                "video.is_depth_map": False, "video.fps": int(round(fps)), "video.channels": 3,
                "has_audio": bool(container.streams.audio)}


def _info(dataset: NVDDataset, found: Contents, features: dict, episodes: int, frames: int, tasks: int) -> dict:
    from narrated import __version__

    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "kuka_iiwa_sim" if dataset.info.get("has_ground_truth") else None,
        "total_episodes": episodes, "total_frames": frames, "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
        "fps": int(round(dataset.fps)), "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH, "video_path": VIDEO_PATH, "features": features,
        "narrated": {
            "exported_by": f"narrated {__version__} (narrated export --format lerobot)",
            "lerobot_codebase_version": CODEBASE_VERSION,
            "source": dataset.root.name, "source_format_version": dataset.info.get("format_version"),
            "source_generator": dataset.info.get("generator"), "split": dataset.info.get("split"),
            "episode": "one narrated demonstration (narration segment); task = its sentence",
            "action": "the teacher's gripper command for the next frame" if found.gripper else None,
            "ground_truth": ["gt.relations", "gt.demo_index", "object poses in observation.state"]
            if found.poses else [],
            "lacking": list(found.lacking),
        },
    }


class _Stats:
    """Per-feature min / max / mean / std / count, accumulated over data tables and decoded frames."""

    def __init__(self) -> None:
        self.columns: dict[str, list[np.ndarray]] = {}
        self.pixels = [np.zeros(3), np.zeros(3), np.full(3, np.inf), np.full(3, -np.inf), 0]

    def add_table(self, table) -> None:
        for name in table.column_names:
            if name in GOAL_COLUMNS:
                continue
            values = np.asarray(table[name].to_pylist(), dtype=np.float64)
            self.columns.setdefault(name, []).append(values.reshape(len(values), -1))

    def add_frames(self, frames, keep: set[int]) -> None:
        total, squares, low, high, count = self.pixels
        for index, frame in enumerate(frames):
            if index not in keep:
                continue
            pixels = frame.reshape(-1, 3).astype(np.float64) / 255.0
            total += pixels.sum(0)
            squares += (pixels ** 2).sum(0)
            low, high = np.minimum(low, pixels.min(0)), np.maximum(high, pixels.max(0))
            count += len(pixels)
        self.pixels = [total, squares, low, high, count]

    def result(self, features: dict) -> dict[str, dict[str, list]]:
        out = {}
        for name, parts in self.columns.items():
            values = np.concatenate(parts)
            out[name] = {"min": values.min(0).tolist(), "max": values.max(0).tolist(),
                         "mean": values.mean(0).tolist(), "std": values.std(0).tolist(), "count": [len(values)]}
        total, squares, low, high, count = self.pixels
        mean = total / max(count, 1)
        std = np.sqrt(np.maximum(squares / max(count, 1) - mean ** 2, 0.0))
        frames = count // max(1, features[VIDEO_KEY]["shape"][0] * features[VIDEO_KEY]["shape"][1])
        out[VIDEO_KEY] = {key: [[[float(v)]] for v in values] for key, values in
                          (("min", low), ("max", high), ("mean", mean), ("std", std))}
        out[VIDEO_KEY]["count"] = [int(frames)]
        return out


def export_lerobot(data: Path, out: Path, overwrite: bool = False, keyframe_interval: int | None = None
                   ) -> dict[str, Any]:
    """Export the NVD dataset `data` as a LeRobot v3.0 dataset at `out`, atomically.

    Built in a temporary folder beside `out` and renamed onto it at the end: on any error nothing is
    left at `out` (an existing `out` is only replaced, with `overwrite`, once the new one is complete).

    Raises:
        IngestError: `out` is a file, or holds files (without `overwrite`).
        LeRobotError: the dataset cannot be exported.
        DatasetError: `data` is not a readable dataset.
    """
    from narrated.demos.ingest import _check_out, _move_into_place

    _refuse_lerobot_source(Path(data))
    dataset = NVDDataset(data)
    out = Path(out)
    _check_out(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.export-", dir=out.parent))
    try:
        summary = write_lerobot(dataset, staging, keyframe_interval)
        read_lerobot(staging)  # the folder must pass our own reader's checks before it takes the name
        _move_into_place(staging, out, overwrite)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    return {**summary, "out": out}


def _refuse_lerobot_source(data: Path) -> None:
    """A LeRobot folder given as --data gets told how to bring it in, not a format-version error."""
    try:
        info = json.loads((data / "meta" / "info.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return  # NVDDataset says what is wrong
    if isinstance(info, dict) and "codebase_version" in info:
        raise LeRobotError(f"--data {data} is a LeRobot dataset already; to use it here, make it a narrated "
                           "dataset with `narrated ingest FOLDER --out DIR`")


# ---------------------------------------------------------------------------------------------- reading


@dataclass
class LeRobotFolder:
    """A checked LeRobot v3.0 dataset folder.

    Attributes:
        root: the folder.
        info: ``meta/info.json``.
        tasks: task strings by task_index.
        episodes: one dict per episode (``meta/episodes``), in episode order.
        video_key: the camera whose videos are read.
    """

    root: Path
    info: dict[str, Any]
    tasks: dict[int, str]
    episodes: list[dict[str, Any]]
    video_key: str

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    def video_file(self, episode: dict[str, Any]) -> Path:
        """The mp4 holding `episode`'s frames of the camera `video_key`."""
        key = self.video_key
        return self.root / self.info["video_path"].format(
            video_key=key, chunk_index=int(episode[f"videos/{key}/chunk_index"]),
            file_index=int(episode[f"videos/{key}/file_index"]))

    def data_table(self):
        """All frames (``data/*/*.parquet``) as one pyarrow Table."""
        import pyarrow.parquet as pq

        paths = sorted((self.root / "data").glob("*/*.parquet"))
        if not paths:
            raise LeRobotError(f"{self.root}/data holds no parquet file; the dataset is incomplete")
        import pyarrow as pa

        return pa.concat_tables([pq.read_table(p) for p in paths])


def read_lerobot(path: str | Path) -> LeRobotFolder:
    """Open and check a LeRobot dataset folder of codebase version v3.0.

    Raises:
        LeRobotError: not a LeRobot folder, another version, no video feature, an episode without a task,
            or a missing video file -- one line saying which and what to do.
    """
    import pyarrow.parquet as pq

    root = Path(path)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise LeRobotError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise LeRobotError(f"{info_path} is not valid JSON ({error}); re-export the dataset") from error
    version = info.get("codebase_version")
    if version is None:
        what = "a narrated dataset, not a LeRobot one" if "format_version" in info else "not a LeRobot dataset"
        raise LeRobotError(f"{root} is {what} (meta/info.json has no codebase_version); give ingest a video file "
                           "or a LeRobot v3.0 folder")
    if version != CODEBASE_VERSION:
        raise LeRobotError(f"{root} is a LeRobot {version} dataset; narrated reads LeRobot "
                           f"{CODEBASE_VERSION}: convert it first (lerobot's convert_dataset_v21_to_v30)")
    videos = [k for k, v in (info.get("features") or {}).items() if v.get("dtype") == "video"]
    if not videos:
        raise LeRobotError(f"{root} has no video feature in meta/info.json; narrated needs a camera's video")
    tasks = _read_tasks(root / "meta" / "tasks.parquet")
    paths = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not paths:
        raise LeRobotError(f"{root}/meta/episodes holds no parquet file; the dataset is incomplete")
    episodes = sorted((row for p in paths for row in pq.read_table(p).to_pylist()),
                      key=lambda row: row["episode_index"])
    folder = LeRobotFolder(root, info, tasks, episodes, VIDEO_KEY if VIDEO_KEY in videos else videos[0])
    for episode in episodes:
        texts = [t for t in (episode.get("tasks") or []) if isinstance(t, str) and t.strip()]
        if not texts:
            raise LeRobotError(f"{root}: episode {episode['episode_index']} has no task text; narrated reads "
                               "each episode's task as its narration, so every episode needs one")
        video = folder.video_file(episode)
        if not video.is_file():
            raise LeRobotError(f"{root}: the video of episode {episode['episode_index']} is missing "
                               f"({video.relative_to(root)}); copy the dataset's videos/ folder too")
    return folder


def _read_tasks(path: Path) -> dict[int, str]:
    """task_index -> task text, from LeRobot's pandas-indexed ``meta/tasks.parquet``."""
    import pyarrow.parquet as pq

    if not path.is_file():
        raise LeRobotError(f"{path} is missing; a LeRobot v3.0 dataset lists its tasks there")
    table = pq.read_table(path)
    index = [c for c in (table.schema.pandas_metadata or {}).get("index_columns", []) if isinstance(c, str)]
    text = index[0] if index else ("task" if "task" in table.column_names else None)
    if text is None or "task_index" not in table.column_names:
        raise LeRobotError(f"{path} has no task text column; re-export the dataset with LeRobot")
    return {int(i): str(t) for i, t in zip(table["task_index"].to_pylist(), table[text].to_pylist(), strict=True)}


# ---------------------------------------------------------------------------------------------- ingesting


def ingest_lerobot(config) -> dict[str, Any]:
    """`narrated ingest FOLDER`: a LeRobot v3.0 dataset as an NVD dataset (task = utterance, episode = segment).

    Each video file of the camera becomes one NVD video (copied as it is); each episode in it one cue of
    the narration, from its ``from_timestamp`` to its ``to_timestamp``, saying its task. Boxes come back
    where the dataset was written by `narrated export` (object slots of ``observation.state``); otherwise
    the frames have none, as for a real video.

    Args:
        config: `narrated.demos.ingest.Config` with ``video`` the folder (``out``, ``overwrite``, ``k`` used).

    Returns:
        The summary of `narrated.demos.ingest.ingest`, summed over the videos.

    Raises:
        LeRobotError: another LeRobot version, an episode without a task, a missing video (`read_lerobot`).
        IngestError: ``--out`` holds files; a video that cannot be decoded.
    """
    from narrated.demos.ingest import _check_out, _move_into_place

    folder = read_lerobot(config.video)
    out = Path(config.out)
    _check_out(out, config.overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.ingest-", dir=out.parent))
    try:
        records = _write_nvd(folder, staging, config.k)
        NVDDataset(staging)  # the folder must open before it takes the real name
        _move_into_place(staging, out, config.overwrite)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    segments = [s for r in records for s in r["narration_segments"]]
    parsed = sum(s["goal"] is not None for s in segments)
    return {"out": out, "video_id": records[0]["video_id"], "n_frames": sum(r["n_frames"] for r in records),
            "fps": folder.fps, "cues": sum(r["cues"] for r in records), "demos": len(segments), "parsed": parsed,
            "unparsed": len(segments) - parsed, "videos": len(records)}


def _write_nvd(folder: LeRobotFolder, root: Path, k: int) -> list[dict[str, Any]]:
    """Write the NVD files of every video of `folder` into `root`; return the episode records."""
    import pyarrow as pa

    from narrated.demos.format import atomic_path, write_info, write_json, write_table

    groups: dict[Path, list[dict[str, Any]]] = {}
    for episode in folder.episodes:
        groups.setdefault(folder.video_file(episode), []).append(episode)
    boxes = _exported_boxes(folder)
    records, tables, size = [], [], None
    for number, (video, episodes) in enumerate(groups.items()):
        vid = _video_id(episodes[0], number, {r["video_id"] for r in records})
        record, table, size = _write_nvd_video(folder, root, video, vid, episodes, boxes, k)
        records.append(record)
        tables.append(table)
    write_table(root / "frames.parquet", pa.concat_tables(tables))
    with atomic_path(root / "meta" / "episodes.jsonl") as tmp:
        tmp.write_text("".join(json.dumps({k_: v for k_, v in r.items() if k_ != "cues"}, sort_keys=True) + "\n"
                               for r in records), encoding="utf-8")
    for record in records:
        write_json(root / "meta" / "episodes" / f"{record['video_id']}.json",
                   {k_: v for k_, v in record.items() if k_ != "cues"})
    write_info(root, _nvd_info(folder, size))
    return records


def _write_nvd_video(folder: LeRobotFolder, root: Path, video: Path, vid: str, episodes: list[dict[str, Any]],
                     boxes: dict[int, dict[int, list[dict]]], k: int):
    """One NVD video: the mp4 copied, the tasks as cues, the frame table (with exported boxes)."""
    import pyarrow as pa

    from narrated.demos.format import Cue, box_struct_type, write_table, write_vtt
    from narrated.demos.ingest import frame_table, narration_segments, probe_video

    target = root / "videos" / f"{vid}.mp4"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(video, target)
    info = probe_video(target)
    if abs(info.fps - folder.fps) > 1e-3:
        raise LeRobotError(f"{video} plays at {info.fps:g} fps but {folder.root}/meta/info.json says "
                           f"{folder.fps:g}; re-encode the video at the dataset's rate")
    key = folder.video_key
    cues = [Cue(float(e[f"videos/{key}/from_timestamp"]), min(float(e[f"videos/{key}/to_timestamp"]), info.duration),
                " ".join(next(t for t in e["tasks"] if t.strip()).split())) for e in episodes]
    write_vtt(root / "narration" / f"{vid}.vtt", cues)
    table = frame_table(vid, info)
    frame_boxes = [[] for _ in range(info.n_frames)]
    for episode in episodes:
        start = round(float(episode[f"videos/{key}/from_timestamp"]) * folder.fps)
        for offset, row in boxes.get(int(episode["episode_index"]), {}).items():
            if 0 <= start + offset < info.n_frames:
                frame_boxes[start + offset] = row
    table = table.set_column(table.column_names.index("boxes"), "boxes",
                             pa.array(frame_boxes, pa.list_(box_struct_type())))
    write_table(root / "frames" / f"{vid}.parquet", table)
    labels = episodes[0].get("narrated/object_labels") or []
    ids = episodes[0].get("narrated/object_ids") or []
    record = {"video_id": vid, "seed": None, "n_frames": info.n_frames, "fps": info.fps,
              "objects": [{"object_id": int(h), "label": label} for h, label in zip(ids, labels, strict=False)],
              "source": str(video.relative_to(folder.root)), "lerobot_episodes": [int(e["episode_index"])
                                                                                   for e in episodes],
              "narration_segments": narration_segments(cues, info, k), "cues": len(cues)}
    return record, table, (info.width, info.height)


def _video_id(episode: dict[str, Any], number: int, taken: set[str]) -> str:
    """The NVD id of a video: the one `narrated export` recorded, else ``lerobot_<number>``."""
    from narrated.errors import PathError, plain_name

    name = episode.get("narrated/video_id")
    try:
        name = plain_name(name, "video id") if isinstance(name, str) else None
    except PathError:
        name = None
    name = name or f"lerobot_{number:06d}"
    return name if name not in taken else f"{name}_{number:06d}"


def _exported_boxes(folder: LeRobotFolder) -> dict[int, dict[int, list[dict]]]:
    """Per episode, per frame index in it, the boxes of the object slots that `narrated export` wrote; {} if none."""
    feature = (folder.info.get("features") or {}).get("observation.state") or {}
    names = list(feature.get("names") or [])
    slots = sorted({n.split(".")[0] for n in names if n.startswith("object") and n.endswith(".visible")})
    if not slots or not all("narrated/object_ids" in e for e in folder.episodes):
        return {}
    columns = {slot: [names.index(f"{slot}.{n}") for n in BOX_NAMES] for slot in slots}
    episodes = {int(e["episode_index"]): e for e in folder.episodes}
    table = folder.data_table().select(["episode_index", "frame_index", "observation.state"])
    out: dict[int, dict[int, list[dict]]] = {}
    for episode_index, frame_index, state in zip(table["episode_index"].to_pylist(),
                                                 table["frame_index"].to_pylist(),
                                                 table["observation.state"].to_pylist(), strict=True):
        episode = episodes[episode_index]
        ids, labels = episode["narrated/object_ids"], episode["narrated/object_labels"]
        frame = []
        for slot, (x1, y1, x2, y2, visible) in ((s, [state[i] for i in columns[s]]) for s in slots):
            number = int(slot.removeprefix("object"))
            if visible and number < len(ids):
                frame.append({"object_id": int(ids[number]), "label": labels[number],
                              "x1": x1, "y1": y1, "x2": x2, "y2": y2})
        out.setdefault(episode_index, {})[frame_index] = frame
    return out


def _nvd_info(folder: LeRobotFolder, size: tuple[int, int] | None) -> dict[str, Any]:
    from narrated import __version__

    source = folder.info.get("narrated") or {}
    return {
        "generator": "narrated ingest (LeRobot v3.0)",
        "narrated_version": __version__,
        "fps": folder.fps,
        "image_size": list(size) if size else None,
        "camera": None,
        "source": {"lerobot": folder.root.name, "codebase_version": folder.info.get("codebase_version"),
                   "video_key": folder.video_key, "exported_by": source.get("exported_by")},
        "seed": None,
        "split": source.get("split") or "real",
        "has_audio": False,
        "has_ground_truth": False,
    }
