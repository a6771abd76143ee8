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

This module holds the layout (names, paths, what the state holds) and the reader: `read_lerobot` checks a
LeRobot folder (version, tasks, videos) and raises `LeRobotError` with one line saying what is wrong.
Writing is `narrated.demos.lerobot_export` (`write_lerobot`, `export_lerobot`); `narrated ingest FOLDER`
turning one into an NVD dataset is `narrated.demos.lerobot_ingest` (`ingest_lerobot`). Their public names
are importable from here too.
"""

from __future__ import annotations

import importlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from narrated.demos.dataset import NVDDataset
from narrated.demos.format import GRIPPER_COLUMNS, DatasetError
from narrated.errors import PathError, inside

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

    def data_table(self, columns: tuple[str, ...] = ("episode_index", "frame_index", "observation.state")):
        """The frames (``data/*/*.parquet``), their `columns` only, as one pyarrow Table; each file must be readable
        and hold those columns (`LeRobotError` naming the file)."""
        import pyarrow as pa

        paths = sorted((self.root / "data").glob("*/*.parquet"))
        if not paths:
            raise LeRobotError(f"{self.root}/data holds no parquet file; the dataset is incomplete")
        tables = []
        for path in paths:
            table = read_parquet(path)
            missing = [c for c in columns if c not in table.column_names]
            if missing:
                raise LeRobotError(f"{path} lacks the column(s) {', '.join(missing)}; re-export the dataset")
            tables.append(table.select(list(columns)))
        try:
            return pa.concat_tables(tables)
        except pa.ArrowInvalid as error:
            raise LeRobotError(f"{self.root}/data: its parquet files disagree on column types ({error}); re-export the "
                               "dataset") from None


def read_parquet(path: Path):
    """The pyarrow Table of one parquet file; a truncated or non-parquet file is a `LeRobotError` naming it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as error:
        detail = " ".join(str(error).split())[:200]
        raise LeRobotError(f"{path} cannot be read as parquet ({detail}); it is damaged or truncated: copy or "
                           "re-export the dataset") from None


def read_lerobot(path: str | Path) -> LeRobotFolder:
    """Open a LeRobot dataset folder of codebase version v3.0, checked against the layout before anything is read
    from it: ``meta/info.json`` (an object; ``codebase_version``, ``fps``, ``features``, ``video_path``), the tasks
    and episode tables (readable; the columns narrated reads, of the right kinds), episode indices (integers >= 0,
    each once, as many as ``total_episodes``), time spans (finite, 0 <= from < to), and every video inside the
    folder and there.

    Raises:
        LeRobotError: one line naming the file (and the episode) and saying what to do.
    """
    root = Path(path)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise LeRobotError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8-sig"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        raise LeRobotError(f"{info_path} is not valid JSON ({error}); re-export the dataset") from error
    if not isinstance(info, dict):
        raise LeRobotError(f"{info_path} holds a JSON {type(info).__name__}, not an object; re-export the dataset")
    version = info.get("codebase_version")
    if version is None:
        what = "a narrated dataset, not a LeRobot one" if "format_version" in info else "not a LeRobot dataset"
        raise LeRobotError(f"{root} is {what} (meta/info.json has no codebase_version); give ingest a video file "
                           "or a LeRobot v3.0 folder")
    if version != CODEBASE_VERSION:
        how = ("convert it first (lerobot's convert_dataset_v21_to_v30)" if str(version).startswith(("v1", "v2"))
               else f"write it as {CODEBASE_VERSION}, or use a narrated that reads {version}")
        raise LeRobotError(f"{root} is a LeRobot {version} dataset; narrated reads LeRobot {CODEBASE_VERSION}: {how}")
    video_key = _check_info(info, info_path)
    tasks = _read_tasks(root / "meta" / "tasks.parquet")
    paths = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not paths:
        raise LeRobotError(f"{root}/meta/episodes holds no parquet file; the dataset is incomplete")
    rows = [(p, row) for p in paths for row in _episode_rows(p, video_key)]
    if not rows:
        raise LeRobotError(f"{root}/meta/episodes lists no episode; there is nothing to ingest (re-export the dataset)")
    _check_indices(rows, info, info_path)
    episodes = sorted((row for _, row in rows), key=lambda row: row["episode_index"])
    folder = LeRobotFolder(root, info, tasks, episodes, video_key)
    where = {row["episode_index"]: p for p, row in rows}
    for episode in episodes:
        _check_episode(folder, episode, where[episode["episode_index"]])
    return folder


def _check_info(info: dict[str, Any], info_path: Path) -> str:
    """The camera to read, once ``meta/info.json``'s fields that narrated uses are checked."""
    fps = info.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not math.isfinite(fps) or not 0 < fps <= 1000:
        raise LeRobotError(f"{info_path}: fps is {fps!r}; it must be the frame rate, a number in (0, 1000] "
                           "(re-export the dataset, or add \"fps\")")
    features = info.get("features")
    if not isinstance(features, dict) or not all(isinstance(v, dict) for v in features.values()):
        raise LeRobotError(f"{info_path}: features must be an object of objects (name -> {{dtype, shape, ...}}); "
                           "re-export the dataset")
    videos = [k for k, v in features.items() if v.get("dtype") == "video"]
    if not videos:
        raise LeRobotError(f"{info_path.parent.parent} has no video feature in meta/info.json; narrated needs a "
                           "camera's video")
    template = info.get("video_path")
    try:
        if not isinstance(template, str):
            raise KeyError("video_path")
        template.format(video_key=videos[0], chunk_index=0, file_index=0)
    except (KeyError, IndexError, ValueError) as error:
        raise LeRobotError(f"{info_path}: video_path is {template!r}; it must be a path template such as "
                           f"{VIDEO_PATH!r} ({type(error).__name__}: {error})") from None
    return VIDEO_KEY if VIDEO_KEY in videos else videos[0]


def _episode_rows(path: Path, video_key: str) -> list[dict[str, Any]]:
    """The rows of one episodes file, once it holds the columns narrated reads."""
    table = read_parquet(path)
    needed = ["episode_index", "tasks", *(f"videos/{video_key}/{n}" for n in ("chunk_index", "file_index",
                                                                               "from_timestamp", "to_timestamp"))]
    missing = [c for c in needed if c not in table.column_names]
    if missing:
        raise LeRobotError(f"{path} lacks the column(s) {', '.join(missing)}; a LeRobot v3.0 episodes table has "
                           "them: re-export the dataset")
    return table.to_pylist()


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _check_indices(rows: list[tuple[Path, dict[str, Any]]], info: dict[str, Any], info_path: Path) -> None:
    seen: dict[int, Path] = {}
    for path, row in rows:
        index = row["episode_index"]
        if not _whole(index):
            raise LeRobotError(f"{path}: an episode_index is {index!r}; episode indices are integers >= 0")
        if index in seen:
            raise LeRobotError(f"{path}: episode_index {index} appears twice (also in {seen[index]}); each episode "
                               "is listed once: re-export the dataset")
        seen[index] = path
    total = info.get("total_episodes")
    if _whole(total) and total != len(seen):
        raise LeRobotError(f"{info_path} says total_episodes {total}, but meta/episodes lists {len(seen)}; copy the "
                           "whole dataset or re-export it")


def _check_episode(folder: LeRobotFolder, episode: dict[str, Any], path: Path) -> None:
    """An episode's task, time span and video file (inside the folder, there)."""
    number, key = episode["episode_index"], folder.video_key
    tasks = episode.get("tasks")
    texts = [t for t in tasks if isinstance(t, str) and t.strip()] if isinstance(tasks, list) else []
    if not texts:
        raise LeRobotError(f"{folder.root}: episode {number} has no task text; narrated reads "
                           "each episode's task as its narration, so every episode needs one")
    for name in ("chunk_index", "file_index"):
        if not _whole(episode[f"videos/{key}/{name}"]):
            raise LeRobotError(f"{path}: episode {number} has videos/{key}/{name} {episode[f'videos/{key}/{name}']!r};"
                               " it must be an integer >= 0")
    start, end = episode[f"videos/{key}/from_timestamp"], episode[f"videos/{key}/to_timestamp"]
    if not all(isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in (start, end)) \
            or not 0 <= start < end:
        raise LeRobotError(f"{path}: episode {number} spans {start!r} -> {end!r} s of its video; from_timestamp and "
                           "to_timestamp must be finite with 0 <= from < to")
    video = folder.video_file(episode)
    try:
        inside(folder.root, video, f"the video of episode {number}")
    except PathError as error:
        raise LeRobotError(str(error)) from None
    if not video.is_file():
        raise LeRobotError(f"{folder.root}: the video of episode {number} is missing "
                           f"({video.relative_to(folder.root)}); copy the dataset's videos/ folder too")


def _read_tasks(path: Path) -> dict[int, str]:
    """task_index -> task text, from LeRobot's pandas-indexed ``meta/tasks.parquet``."""
    if not path.is_file():
        raise LeRobotError(f"{path} is missing; a LeRobot v3.0 dataset lists its tasks there")
    table = read_parquet(path)
    index = [c for c in (table.schema.pandas_metadata or {}).get("index_columns", []) if isinstance(c, str)]
    text = index[0] if index else ("task" if "task" in table.column_names else None)
    if text is None or "task_index" not in table.column_names:
        raise LeRobotError(f"{path} has no task text column; re-export the dataset with LeRobot")
    return {int(i): str(t) for i, t in zip(table["task_index"].to_pylist(), table[text].to_pylist(), strict=True)
            if i is not None}



#: Public names of the writing and ingesting modules, importable from here as before the split.
_MOVED = {name: "narrated.demos.lerobot_export" for name in ("write_lerobot", "export_lerobot")}
_MOVED["ingest_lerobot"] = "narrated.demos.lerobot_ingest"


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
