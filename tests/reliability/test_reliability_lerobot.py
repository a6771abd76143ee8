"""`narrated ingest FOLDER` of a damaged LeRobot v3.0 folder (issue 24 item 8): the folder is checked against the
layout before anything is read from it, and each fault is one line naming the file (and the episode), exit 2, with
nothing written -- never a KeyError, an ArrowInvalid traceback, a video outside the folder followed, or a dataset
that narrated's own reader then refuses."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from reliability_harness import assert_one_line_error

from narrated.demos.lerobot import VIDEO_KEY

EPISODES = Path("meta/episodes/chunk-000/file-000.parquet")
INFO = Path("meta/info.json")
FROM, TO = f"videos/{VIDEO_KEY}/from_timestamp", f"videos/{VIDEO_KEY}/to_timestamp"


@pytest.fixture(scope="module")
def exported(tiny_dataset_factory, tmp_path_factory) -> Path:
    """A LeRobot export of 2 simulated videos of 2 demonstrations each (4 episodes), 32 px."""
    from narrated.demos.export import Config, export

    out = tmp_path_factory.mktemp("lerobot") / "lr"
    export(Config(data=tiny_dataset_factory(videos=2, demos=2, image_size=32), out=out))
    return out


def _info(root: Path, change) -> None:
    info = json.loads((root / INFO).read_text())
    change(info)
    (root / INFO).write_text(json.dumps(info))


def _episodes(root: Path, column: str, change, kind=None) -> None:
    table = pq.read_table(root / EPISODES)
    values = change(table[column].to_pylist())
    array = pa.array(values, kind) if kind is not None else pa.array(values)
    pq.write_table(table.set_column(table.column_names.index(column), column, array), root / EPISODES)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _drop(path: Path, column: str) -> None:
    table = pq.read_table(path)
    pq.write_table(table.drop_columns([column]), path)


def _link_video_outside(root: Path) -> None:
    video = root / "videos" / VIDEO_KEY / "chunk-000" / "file-000.mp4"
    outside = root.parent / "elsewhere.mp4"
    shutil.copyfile(video, outside)
    video.unlink()
    video.symlink_to(outside)


def _set(values, index, value):
    values[index] = value
    return values


# name: (damage, message fragment, file the line names)
DAMAGES = {
    "info-not-an-object": (lambda r: (r / INFO).write_text("[1, 2]"), "not an object", "info.json"),
    "info-truncated": (lambda r: _truncate(r / INFO), "is not valid JSON", "info.json"),
    "fps-missing": (lambda r: _info(r, lambda i: i.pop("fps")), "fps is None", "info.json"),
    "fps-zero": (lambda r: _info(r, lambda i: i.update(fps=0)), "fps is 0", "info.json"),
    "fps-text": (lambda r: _info(r, lambda i: i.update(fps="10")), "fps is '10'", "info.json"),
    "fps-nan": (lambda r: _info(r, lambda i: i.update(fps=math.nan)), "fps is nan", "info.json"),
    "features-a-list": (lambda r: _info(r, lambda i: i.update(features=["observation.images.camera"])),
                        "features must be an object", "info.json"),
    "feature-a-number": (lambda r: _info(r, lambda i: i["features"].update(extra=3)),
                         "features must be an object", "info.json"),
    "video-path-missing": (lambda r: _info(r, lambda i: i.pop("video_path")), "video_path is None", "info.json"),
    "video-path-unknown-field": (lambda r: _info(r, lambda i: i.update(video_path="videos/{camera}/{file_index}.mp4")),
                                 "video_path is", "info.json"),
    "video-path-outside": (lambda r: _info(r, lambda i: i.update(
        video_path="../../{video_key}-{chunk_index}-{file_index}.mp4")), "leads outside", "lr"),
    "video-linked-outside": (_link_video_outside, "leads outside", "file-000.mp4"),
    "episodes-truncated": (lambda r: _truncate(r / EPISODES), "cannot be read as parquet", "file-000.parquet"),
    "episodes-not-parquet": (lambda r: (r / EPISODES).write_text("episode_index,tasks\n0,x\n"),
                             "cannot be read as parquet", "file-000.parquet"),
    "episodes-lack-from": (lambda r: _drop(r / EPISODES, FROM), "lacks the column(s) videos/", "file-000.parquet"),
    "episodes-lack-index": (lambda r: _drop(r / EPISODES, "episode_index"), "lacks the column(s) episode_index",
                            "file-000.parquet"),
    "episode-index-twice": (lambda r: _episodes(r, "episode_index", lambda v: _set(v, 2, v[1])), "appears twice",
                            "file-000.parquet"),
    "episode-index-negative": (lambda r: _episodes(r, "episode_index", lambda v: _set(v, 0, -1)),
                               "an episode_index is -1", "file-000.parquet"),
    "episode-index-null": (lambda r: _episodes(r, "episode_index", lambda v: _set(v, 3, None), pa.int64()),
                           "an episode_index is None", "file-000.parquet"),
    "total-episodes-lies": (lambda r: _info(r, lambda i: i.update(total_episodes=9)), "total_episodes 9", "info.json"),
    "span-nan": (lambda r: _episodes(r, FROM, lambda v: _set(v, 1, math.nan)), "episode 1 spans nan", "file-000"),
    "span-reversed": (lambda r: _episodes(r, TO, lambda v: _set(v, 0, 0.0)), "0 <= from < to", "file-000.parquet"),
    "span-negative": (lambda r: _episodes(r, FROM, lambda v: _set(v, 0, -2.0)), "episode 0 spans -2.0", "file-000"),
    "starts-after-the-video": (lambda r: (_episodes(r, FROM, lambda v: _set(v, 1, 100.0)),
                                          _episodes(r, TO, lambda v: _set(v, 1, 101.0))),
                               "past the end of its video", "file-000.mp4"),
    "ends-after-the-video": (lambda r: _episodes(r, TO, lambda v: _set(v, 1, 60.0)), "past the end of its video",
                             "file-000.mp4"),
    "episodes-overlap": (lambda r: _episodes(r, FROM, lambda v: _set(v, 1, v[0] + 0.1)), "before episode 0 ends",
                         "file-000.mp4"),
    "tasks-not-a-list": (lambda r: _episodes(r, "tasks", lambda v: [t[0] for t in v]), "episode 0 has no task text",
                         "lr"),
    "tasks-parquet-truncated": (lambda r: _truncate(r / "meta" / "tasks.parquet"), "cannot be read as parquet",
                                "tasks.parquet"),
    "data-truncated": (lambda r: _truncate(r / "data" / "chunk-000" / "file-001.parquet"),
                       "cannot be read as parquet", "file-001.parquet"),
    "data-lacks-state": (lambda r: _drop(r / "data" / "chunk-000" / "file-000.parquet", "observation.state"),
                         "lacks the column(s) observation.state", "file-000.parquet"),
    "data-unknown-episode": (lambda r: _retag_data(r), "is not one of meta/episodes' episodes", "data"),
    "no-episodes": (lambda r: pq.write_table(pq.read_table(r / EPISODES).slice(0, 0), r / EPISODES),
                    "lists no episode", "meta/episodes"),
    "newer-version": (lambda r: _info(r, lambda i: i.update(codebase_version="v3.1")),
                      "write it as v3.0, or use a narrated that reads v3.1", "lr"),
}


def _retag_data(root: Path) -> None:
    path = root / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(path)
    column = table.column_names.index("episode_index")
    pq.write_table(table.set_column(column, "episode_index", pa.array([99] * table.num_rows, pa.int64())), path)


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_lerobot_folder_is_one_line_naming_the_file(damage, exported, cli, tmp_path):
    change, message, named = DAMAGES[damage]
    folder = tmp_path / "lr"
    shutil.copytree(exported, folder, symlinks=True)
    change(folder)
    outcome = cli(["ingest", str(folder), "--out", "nvd"])
    assert_one_line_error(outcome, "ingest", 2, message)
    assert named in outcome.lines[0], outcome.lines[0]
    assert not (tmp_path / "work" / "nvd").exists()
    assert not [p for p in (tmp_path / "work").iterdir() if p.name.startswith(".nvd")]


def test_the_undamaged_export_still_ingests_and_reads(exported, cli, tmp_path):
    from narrated.demos.dataset import NVDDataset

    outcome = cli(["ingest", str(exported), "--out", "nvd"])
    assert outcome.code == 0, outcome.err
    assert len(NVDDataset(tmp_path / "work" / "nvd").episodes) == 2


def test_episodes_listed_out_of_time_order_ingest_in_time_order(exported, cli, tmp_path):
    from narrated.demos.dataset import NVDDataset

    folder = tmp_path / "lr"
    shutil.copytree(exported, folder)
    _episodes(folder, "episode_index", lambda v: [v[1], v[0], v[3], v[2]])  # index order is not time order
    outcome = cli(["ingest", str(folder), "--out", "nvd"])
    assert outcome.code == 0, outcome.err
    dataset = NVDDataset(tmp_path / "work" / "nvd")
    for episode in dataset.episodes:
        starts = [c.start for c in dataset.narration(episode["video_id"])]
        assert starts == sorted(starts) and len(starts) == 2
