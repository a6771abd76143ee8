"""`narrated ingest FOLDER`: a LeRobot v3.0 dataset as a narrated-demonstration (NVD) dataset.

The LeRobot layout is described in `narrated.demos.lerobot`; `narrated.demos.lerobot_export` writes it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from narrated.demos.dataset import NVDDataset
from narrated.demos.lerobot import BOX_NAMES, LeRobotError, LeRobotFolder, read_lerobot
from narrated.folders import check_out, staged_folder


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
    from narrated.demos.ingest import IngestError

    folder = read_lerobot(config.video)
    out = Path(config.out)
    check_out(out, config.overwrite, IngestError)
    with staged_folder(out, config.overwrite, "ingest", IngestError) as staging:
        records = _write_nvd(folder, staging, config.k)
        NVDDataset(staging)  # the folder must open before it takes the real name
    segments = [s for r in records for s in r["narration_segments"]]
    parsed = sum(s["goal"] is not None for s in segments)
    return {"out": out, "video_id": records[0]["video_id"], "n_frames": sum(r["n_frames"] for r in records),
            "fps": folder.fps, "cues": sum(r["cues"] for r in records), "demos": len(segments), "parsed": parsed,
            "unparsed": len(segments) - parsed, "videos": len(records)}


def _write_nvd(folder: LeRobotFolder, root: Path, k: int) -> list[dict[str, Any]]:
    """Write the NVD files of every video of `folder` into `root`; return the episode records."""
    import pyarrow as pa

    from narrated.atomic import atomic_path, write_json
    from narrated.demos.format import write_info, write_table

    groups: dict[Path, list[dict[str, Any]]] = {}
    for episode in folder.episodes:
        groups.setdefault(folder.video_file(episode), []).append(episode)
    boxes = exported_boxes(folder)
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
    _check_spans(folder, video, episodes, info.duration)
    episodes = sorted(episodes, key=lambda e: e[f"videos/{key}/from_timestamp"])  # cues in time order
    cues = [Cue(float(e[f"videos/{key}/from_timestamp"]), min(float(e[f"videos/{key}/to_timestamp"]), info.duration),
                " ".join(next(t for t in e["tasks"] if isinstance(t, str) and t.strip()).split())) for e in episodes]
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


def _check_spans(folder: LeRobotFolder, video: Path, episodes: list[dict[str, Any]], duration: float) -> None:
    """Each episode's span lies within its video (one frame of slack at the end) and after the previous one's."""
    key, slack = folder.video_key, 1.0 / folder.fps + 1e-6
    previous = None
    for episode in sorted(episodes, key=lambda e: e[f"videos/{key}/from_timestamp"]):
        number = episode["episode_index"]
        start, end = episode[f"videos/{key}/from_timestamp"], episode[f"videos/{key}/to_timestamp"]
        if start >= duration or end > duration + slack:
            raise LeRobotError(f"{folder.root}: episode {number} spans {start:g} -> {end:g} s, past the end of its "
                               f"video {video.relative_to(folder.root)} ({duration:g} s); fix its from/to_timestamp "
                               "in meta/episodes or copy the right video")
        if previous is not None and start < previous[1] - 1e-6:
            raise LeRobotError(f"{folder.root}: episode {number} starts at {start:g} s, before episode {previous[0]} "
                               f"ends ({previous[1]:g} s), in the same video {video.relative_to(folder.root)}; "
                               "episodes of one video must not overlap")
        previous = (number, end)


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


def exported_boxes(folder: LeRobotFolder) -> dict[int, dict[int, list[dict]]]:
    """Per episode, per frame index in it, the boxes of the object slots that `narrated export` wrote; {} if none."""
    feature = (folder.info.get("features") or {}).get("observation.state") or {}
    names = list(feature.get("names") or [])
    slots = sorted({n.split(".")[0] for n in names if n.startswith("object") and n.endswith(".visible")})
    if not slots or not all("narrated/object_ids" in e for e in folder.episodes):
        return {}
    columns = {slot: [names.index(f"{slot}.{n}") for n in BOX_NAMES if f"{slot}.{n}" in names] for slot in slots}
    if any(len(c) != len(BOX_NAMES) for c in columns.values()):
        return {}  # an object slot without its whole box: not narrated's export, no boxes read
    episodes = {int(e["episode_index"]): e for e in folder.episodes}
    table = folder.data_table()
    out: dict[int, dict[int, list[dict]]] = {}
    for episode_index, frame_index, state in zip(table["episode_index"].to_pylist(),
                                                 table["frame_index"].to_pylist(),
                                                 table["observation.state"].to_pylist(), strict=True):
        episode = episodes.get(episode_index)
        if episode is None or not isinstance(frame_index, int) or not isinstance(state, list) \
                or len(state) != len(names):
            raise LeRobotError(f"{folder.root}/data: a frame (episode_index {episode_index!r}, frame_index "
                               f"{frame_index!r}) is not one of meta/episodes' episodes or its observation.state is "
                               f"not {len(names)} numbers; re-export the dataset")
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
