"""`narrated score-frames`: per-frame score, decision and progress of every episode, for an NVD dataset, its LeRobot
export and an ingested 'real' video whose boxes come from an open-vocabulary detector; the progress file in
LeRobot's layout, the plots, the Rerun recordings read back, and the one-line errors."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from narrated.cli import main
from narrated.demos.dataset import NVDDataset
from narrated.demos.segment import segment
from narrated.detect import detections_from_boxes, match_goal, matcher_for_dataset
from narrated.progressbar import PREFIX as PROGRESS_PREFIX
from narrated.reward.detector import RewardDetector
from narrated.reward.frames import Config, score_frames
from narrated.reward.frames.score import PROGRESS_COLUMN, PROGRESS_NAME, TABLE_NAME


@pytest.fixture(scope="module")
def progress_checkpoint(tmp_path_factory) -> Path:
    """The shipped checkpoint with a (freshly initialised) progress head, saved as a format-2 checkpoint."""
    reward = RewardDetector.load()
    reward.model.add_progress_head(seed=0)
    return reward.save(tmp_path_factory.mktemp("ck") / "progress")


@pytest.fixture(scope="module")
def scored(tiny_dataset_factory, progress_checkpoint, tmp_path_factory):
    """(the NVD dataset, its output folder, the frame table): scored with plots and Rerun recordings."""
    pytest.importorskip("rerun")
    data = tiny_dataset_factory()
    out = tmp_path_factory.mktemp("scored") / "out"
    summary = score_frames(Config(data=data, out=out, checkpoint=progress_checkpoint, plots=True, rerun=True),
                           progress=False)
    assert summary.progress and summary.episodes == summary.plots == summary.recordings
    return data, out, pq.read_table(out / TABLE_NAME)


def test_rows_are_the_demonstrations_frames_numbered_as_export_numbers_them(scored):
    data, _, table = scored
    dataset = NVDDataset(data)
    spans = [(vid, seg) for vid in dataset.video_ids
             for seg in segment(dataset.narration(vid), dataset.episode(vid)["n_frames"], dataset.fps)]
    rows = table.to_pylist()
    assert len(rows) == sum(seg.end_frame - seg.start_frame for _, seg in spans)
    assert [r["index"] for r in rows] == list(range(len(rows)))
    expected = [(number, vid, seg.utterance, offset, seg.start_frame + offset)
                for number, (vid, seg) in enumerate(spans) for offset in range(seg.end_frame - seg.start_frame)]
    found = [(r["episode_index"], r["video_id"], r["task"], r["frame_index"], r["video_frame"]) for r in rows]
    assert found == expected


def test_scores_are_the_detectors_on_the_datasets_boxes(scored, progress_checkpoint):
    data, _, table = scored
    dataset = NVDDataset(data)
    reward = RewardDetector.load(progress_checkpoint)
    matcher = matcher_for_dataset(dataset.info)
    boxes = {vid: dataset.video_frames(vid)["boxes"].to_pylist() for vid in dataset.video_ids}
    rows = table.to_pylist()
    for row in rows[::7]:
        goal = reward.parse(row["task"])
        pair = match_goal(goal.subject, goal.object, detections_from_boxes(boxes[row["video_id"]][row["video_frame"]]),
                          matcher)
        assert row["detected"] == (pair is not None)
        if pair is None:
            assert row["score"] is row["decision"] is row["progress"] is row["margin"] is None
            continue
        assert row["subject_box"] == pytest.approx(pair[0].box) and row["object_box"] == pytest.approx(pair[1].box)
        args = (row["task"], [pair[0].box], [pair[1].box], (64, 64))
        assert row["score"] == pytest.approx(reward.score_boxes_batch(*args)[0])
        assert row["progress"] == pytest.approx(reward.progress_boxes_batch(*args)[0])
        assert row["threshold"] == pytest.approx(reward.threshold(row["task"]))
    for row in rows:
        if row["detected"]:
            assert row["margin"] == pytest.approx(row["score"] - row["threshold"])
            assert row["decision"] == (row["score"] > row["threshold"]) and 0.0 <= row["progress"] <= 1.0
    assert sum(r["detected"] for r in rows) > len(rows) // 2


def test_progress_file_has_lerobots_layout(scored):
    _, out, table = scored
    progress = pq.read_table(out / PROGRESS_NAME)
    assert progress.column_names == ["index", "episode_index", "frame_index", PROGRESS_COLUMN]
    assert [str(progress.schema.field(n).type) for n in progress.column_names] == ["int64"] * 3 + ["float"]
    assert b"reward_model_path" in progress.schema.metadata
    for name in ("index", "episode_index", "frame_index"):
        assert progress[name].to_pylist() == table[name].to_pylist()
    expected = np.array([np.nan if v is None else v for v in table["progress"].to_pylist()], dtype=np.float32)
    np.testing.assert_array_equal(progress[PROGRESS_COLUMN].to_numpy(), expected)


def test_same_dataset_twice_gives_the_same_table(scored, progress_checkpoint, tmp_path):
    data, _, table = scored
    score_frames(Config(data=data, out=tmp_path / "again", checkpoint=progress_checkpoint), progress=False)
    assert pq.read_table(tmp_path / "again" / TABLE_NAME).equals(table)
    assert sorted(p.name for p in (tmp_path / "again").iterdir()) == sorted([TABLE_NAME, PROGRESS_NAME])


def test_plots_and_recordings_one_per_episode(scored):
    _, out, table = scored
    episodes = sorted(set(table["episode_index"].to_pylist()))
    assert sorted(p.name for p in (out / "plots").iterdir()) == [f"episode_{e:06d}.png" for e in episodes]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in (out / "plots").iterdir())
    assert sorted(p.name for p in (out / "rerun").iterdir()) == [f"episode_{e:06d}.rrd" for e in episodes]


def test_recording_scalars_read_back_equal_the_table(scored):
    from narrated.reward.frames.views import recording_scalars, recording_texts

    _, out, table = scored
    rows = table.to_pylist()
    for episode in sorted({r["episode_index"] for r in rows}):
        mine = [r for r in rows if r["episode_index"] == episode]
        path = out / "rerun" / f"episode_{episode:06d}.rrd"
        read = recording_scalars(path)
        detected = [r for r in mine if r["detected"]]
        for entity, column in (("score", "score"), ("threshold", "threshold"), ("margin", "margin"),
                               ("progress", "progress")):
            assert read[f"reward/{entity}"] == {r["frame_index"]: r[column] for r in detected}, (episode, entity)
        assert read["reward/decision"] == {r["frame_index"]: float(r["decision"]) for r in detected}
        assert list(recording_texts(path)) == [mine[0]["task"]]


def test_lerobot_export_scores_row_for_row(scored, progress_checkpoint, tmp_path):
    from narrated.demos.lerobot_export import export_lerobot

    data, out, table = scored
    lerobot = export_lerobot(data, tmp_path / "lr")["out"]
    summary = score_frames(Config(data=lerobot, out=tmp_path / "scored", checkpoint=progress_checkpoint),
                           progress=False)
    assert summary.kind == "lerobot"
    theirs = pq.read_table(tmp_path / "scored" / TABLE_NAME)
    for name in ("index", "episode_index", "frame_index", "task", "detected", "decision"):
        assert theirs[name].to_pylist() == table[name].to_pylist(), name
    for name in ("score", "progress"):
        np.testing.assert_allclose(theirs[name].to_numpy(zero_copy_only=False),
                                   table[name].to_numpy(zero_copy_only=False), rtol=1e-6)
    frames = pq.read_table(next((lerobot / "data").glob("*/*.parquet"))).select(["index", "episode_index",
                                                                                 "frame_index"])
    ours = set(zip(*(theirs[n].to_pylist() for n in ("index", "episode_index", "frame_index")), strict=True))
    assert set(zip(*(frames[n].to_pylist() for n in frames.column_names), strict=True)) <= ours
    progress = pq.read_table(tmp_path / "scored" / PROGRESS_NAME)
    assert progress.select(["index", "episode_index", "frame_index"]).equals(
        pq.read_table(out / PROGRESS_NAME).select(["index", "episode_index", "frame_index"]))


def test_a_checkpoint_without_progress_head_says_so_once(tiny_dataset_factory, tiny_checkpoint, tmp_path, capsys):
    assert not RewardDetector.load(tiny_checkpoint).has_progress
    main(["score-frames", "--data", str(tiny_dataset_factory()), "--out", str(tmp_path / "o"),
          "--checkpoint", str(tiny_checkpoint)])
    # Standard output is not a terminal under pytest: the episodes' progress lines come first (narrated.progressbar).
    printed = "".join(line for line in capsys.readouterr().out.splitlines(keepends=True)
                      if not line.startswith(PROGRESS_PREFIX))
    assert printed.count("no progress head") == 1 and printed.startswith(f"wrote {tmp_path / 'o'}")
    table = pq.read_table(tmp_path / "o" / TABLE_NAME)
    assert table["progress"].null_count == table.num_rows and table["score"].null_count < table.num_rows
    assert not (tmp_path / "o" / PROGRESS_NAME).exists()


# ------------------------------------------------------------------------------ ingested 'real' video


def _tiny_owlv2(folder: Path) -> Path:
    """The tiny random-weight OWLv2 of tests/detect (its conftest is not visible from here)."""
    pytest.importorskip("transformers")
    path = Path(__file__).parents[1] / "detect" / "conftest.py"
    spec = importlib.util.spec_from_file_location("detect_fixtures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.build_tiny_owlv2(folder)


@pytest.fixture(scope="module")
def ingested(tiny_dataset_factory, tmp_path_factory) -> tuple[Path, Path]:
    """(an ingested simulated video with boxes from the tiny OWLv2 every 4th frame, the OWLv2 folder)."""
    from narrated.demos.ingest import Config as IngestConfig
    from narrated.demos.ingest import ingest

    owl = _tiny_owlv2(tmp_path_factory.mktemp("owlv2"))
    root = tiny_dataset_factory(videos=1, seed=3, demos=4, image_size=64)
    vid = NVDDataset(root).video_ids[0]
    out = tmp_path_factory.mktemp("real") / "data"
    ingest(IngestConfig(video=str(root / "videos" / f"{vid}.mp4"), transcript=root / "narration" / f"{vid}.vtt",
                        out=out, detector=f"owlv2:{owl}", detector_threshold=0.0, detect_stride=4))
    return out, owl


def test_ingested_video_is_scored_on_the_frames_its_detector_filled(ingested, tmp_path):
    data, _ = ingested
    summary = score_frames(Config(data=data, out=tmp_path / "o"), progress=False)
    table = pq.read_table(tmp_path / "o" / TABLE_NAME).to_pylist()
    boxes = NVDDataset(data).frames()["boxes"].to_pylist()
    assert summary.kind == "nvd" and 0 < summary.detected < summary.frames
    for row in table:
        if not boxes[row["video_frame"]]:  # a frame the detector did not run on
            assert not row["detected"] and row["score"] is None
    assert all(row["score"] is not None for row in table if row["detected"])


def test_detector_option_detects_every_frame(ingested, tmp_path):
    data, owl = ingested
    pytest.importorskip("rerun")
    summary = score_frames(Config(data=data, out=tmp_path / "o", detector=f"owlv2:{owl}", detector_threshold=0.0,
                                  rerun=True), progress=False)
    table = pq.read_table(tmp_path / "o" / TABLE_NAME)
    parsed = table.filter(table["goal_relation"].is_valid())
    assert summary.detected == parsed.num_rows > 0 and summary.recordings == summary.episodes


# ------------------------------------------------------------------------------ errors


def _error(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(["score-frames", *argv])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("narrated score-frames: error: "), lines
    return lines[0]


def test_bad_inputs_get_one_line_and_leave_nothing(tiny_dataset_factory, tmp_path, capsys):
    data = str(tiny_dataset_factory())
    out = tmp_path / "out"
    assert "no such folder" in _error(capsys, "--data", str(tmp_path / "missing"), "--out", str(out))
    (tmp_path / "empty").mkdir()
    assert "not a dataset" in _error(capsys, "--data", str(tmp_path / "empty"), "--out", str(out))
    assert "reward checkpoint" in _error(capsys, "--data", data, "--out", str(out), "--checkpoint",
                                         str(tmp_path / "empty"))
    assert "overlap" in _error(capsys, "--data", data, "--out", str(Path(data) / "scores"))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("mine")
    assert "already holds files" in _error(capsys, "--data", data, "--out", str(tmp_path / "full"))
    assert "torch device" in _error(capsys, "--data", data, "--out", str(out), "--device", "gpu")
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["empty", "full"]


def test_a_failure_half_way_leaves_nothing(tiny_dataset_factory, tmp_path, monkeypatch):
    import narrated.reward.frames as frames

    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("boom")
        return real(*args, **kwargs)

    real = frames.score_episode
    monkeypatch.setattr(frames, "score_episode", failing)
    with pytest.raises(RuntimeError, match="boom"):
        score_frames(replace(Config(data=tiny_dataset_factory(), out=tmp_path / "o"), plots=True), progress=False)
    assert list(tmp_path.iterdir()) == []
