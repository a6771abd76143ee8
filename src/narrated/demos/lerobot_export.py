"""`narrated export --format lerobot`: write a narrated-demonstration dataset as a LeRobot v3.0 dataset.

The layout and the mapping of every column are described in `narrated.demos.lerobot` and docs/datasets.md.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from narrated.demos.dataset import NVDDataset
from narrated.demos.lerobot import (
    ACTION_NAMES,
    BOX_NAMES,
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    GOAL_COLUMNS,
    POSE_NAMES,
    VIDEO_KEY,
    VIDEO_PATH,
    Contents,
    LeRobotError,
    contents,
    read_lerobot,
    state_names,
)
from narrated.folders import check_out, staged_folder
from narrated.progressbar import bar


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
    for file_number, vid in enumerate(bar(dataset.video_ids, desc="videos", unit="video")):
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
    from narrated.demos.ingest import IngestError

    _refuse_lerobot_source(Path(data))
    dataset = NVDDataset(data)
    out = Path(out)
    check_out(out, overwrite, IngestError)
    with staged_folder(out, overwrite, "export", IngestError) as staging:
        summary = write_lerobot(dataset, staging, keyframe_interval)
        read_lerobot(staging)  # the folder must pass our own reader's checks before it takes the name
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

