"""`narrated export --format lerobot` and `narrated ingest LEROBOT_FOLDER`, checked by the real readers."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from narrated.demos.export import Config as ExportConfig
from narrated.demos.export import export
from narrated.demos.format import GRIPPER_COLUMNS, DatasetError, NVDDataset, write_table
from narrated.demos.ingest import Config as IngestConfig
from narrated.demos.ingest import ingest
from narrated.demos.lerobot import CODEBASE_VERSION, VIDEO_KEY, LeRobotError, read_lerobot


@pytest.fixture(scope="module")
def exported(tiny_dataset_factory, tmp_path_factory):
    """(the NVD dataset, its LeRobot export): 2 videos of 3 demonstrations, 64 x 64."""
    source = tiny_dataset_factory()
    out = tmp_path_factory.mktemp("lerobot") / "lr"
    summary = export(ExportConfig(data=source, out=out))
    return source, out, summary


def _lerobot_dataset_class():
    """`LeRobotDataset` of the standalone package, or skip saying why it cannot run here."""
    try:
        from ledataset.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as error:
        pytest.skip(f"LeRobotDataset cannot be imported ({error}): install the 'lerobot' extra "
                    "(lerobot-dataset) with a torchvision that loads with this torch; PyPI's only torchvision "
                    "for torch 2.13.0 is a CUDA build, which the CPU torch cannot load")
    except RuntimeError as error:  # torchvision's operators missing (CUDA torchvision beside a CPU torch)
        pytest.skip(f"LeRobotDataset's torchvision does not load with this torch ({error})")
    return LeRobotDataset


def test_export_layout_and_metadata(exported):
    source, out, summary = exported
    data = NVDDataset(source)
    demos = [d for vid in data.video_ids for d in data.episode(vid)["gt_demos"]]
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == CODEBASE_VERSION == "v3.0"
    assert info["narrated"]["lerobot_codebase_version"] == "v3.0" and info["narrated"]["lacking"] == []
    assert info["total_episodes"] == summary["episodes"] == len(demos)
    assert info["total_frames"] == sum(data.episode(v)["n_frames"] for v in data.video_ids)
    assert info["fps"] == data.fps and info["features"][VIDEO_KEY]["info"]["video.codec"] == "h264"
    assert "action" in info["features"] and info["features"]["observation.state"]["names"][:4] == [
        "gripper.x", "gripper.y", "gripper.z", "gripper.opening"]
    folder = read_lerobot(out)
    assert [e["tasks"] for e in folder.episodes] == [[d["utterance"] for d in demos][i:i + 1]
                                                     for i in range(len(demos))]
    assert [e["narrated/gt_success"] for e in folder.episodes] == [d["success"] for d in demos]
    assert not list(out.parent.glob(".lr.export-*"))  # the staging folder is gone


def test_lerobot_doctor_finds_no_failure(exported):
    pytest.importorskip("lerobot_doctor", reason="lerobot-doctor is not installed (extra 'export')")
    _, out, _ = exported
    result = subprocess.run([sys.executable, "-m", "lerobot_doctor.cli", "check", str(out), "--json"],
                            capture_output=True, text=True, timeout=300)
    report = json.loads(result.stdout)
    checks = {c["name"]: c["severity"] for c in report["checks"]}
    assert report["codebase_version"] == "v3.0" and report["summary"]["FAIL"] == 0, checks
    assert checks["Metadata & Format Compliance"] == checks["Video Integrity"] == "PASS"
    assert checks["Temporal Consistency"] == checks["Feature Consistency"] == "PASS"


def test_lerobot_dataset_reads_export(exported, tmp_path, monkeypatch):
    LeRobotDataset = _lerobot_dataset_class()
    import datasets
    import torch

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", tmp_path / "cache")
    source, out, _ = exported
    data = NVDDataset(source)
    dataset = LeRobotDataset("narrated/tiny", root=out)
    assert len(dataset) == json.loads((out / "meta" / "info.json").read_text())["total_frames"]
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=8)))
    assert batch[VIDEO_KEY].shape == (8, 3, 64, 64) and batch["observation.state"].shape[0] == 8
    episode = dataset.meta.episodes[len(dataset.meta.episodes) - 1]  # a demonstration of the second video
    vid, start = episode["narrated/video_id"], episode["narrated/start_frame"]
    item = dataset[episode["dataset_from_index"] + 4]
    frame = (item[VIDEO_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(frame, list(data.read_frames(vid))[start + 4])  # not re-encoded
    narrated = [c.text for c in data.narration(vid)]
    assert item["task"] in narrated and item["task"] == episode["tasks"][0]
    rows = data.video_frames(vid).to_pylist()
    np.testing.assert_allclose(item["observation.state"][:4].numpy(), rows[start + 4]["gripper_state"])
    np.testing.assert_allclose(item["action"].numpy(), rows[start + 5]["gripper_command"])


def test_round_trip_through_ingest(exported, tmp_path):
    from narrated.reward.pairs import demonstration_examples

    source, out, _ = exported
    summary = ingest(IngestConfig(video=str(out), out=tmp_path / "back"))
    original, back = NVDDataset(source), NVDDataset(tmp_path / "back")
    assert back.video_ids == original.video_ids and summary["demos"] == summary["parsed"] > 0
    for vid in original.video_ids:
        assert [c.text for c in back.narration(vid)] == [c.text for c in original.narration(vid)]
        assert back.video_frames(vid)["boxes"].to_pylist() == original.video_frames(vid)["boxes"].to_pylist()
        first = next(iter(back.read_frames(vid)))
        np.testing.assert_array_equal(first, next(iter(original.read_frames(vid))))
    # what `narrated finetune` trains on is the same from either dataset
    a, b = demonstration_examples(source), demonstration_examples(tmp_path / "back")
    assert b.segments == a.segments > 0
    np.testing.assert_allclose(b.positives.subject_boxes, a.positives.subject_boxes)


def test_old_format_exports_and_says_what_it_lacks(tiny_dataset_factory, tmp_path):
    old = shutil.copytree(tiny_dataset_factory(), tmp_path / "v1")
    info = json.loads((old / "meta" / "info.json").read_text())
    (old / "meta" / "info.json").write_text(json.dumps({**info, "format_version": 1}))
    table = pq.read_table(old / "frames.parquet")
    write_table(old / "frames.parquet", table.drop_columns(list(GRIPPER_COLUMNS)))
    summary = export(ExportConfig(data=old, out=tmp_path / "lr"))
    assert any("gripper_state" in lack and "format 1" in lack for lack in summary["lacking"])
    features = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())["features"]
    assert "action" not in features and not features["observation.state"]["names"][0].startswith("gripper")


def test_export_is_deterministic(exported, tmp_path):
    source, out, _ = exported
    export(ExportConfig(data=source, out=tmp_path / "again"))
    for path in sorted(p.relative_to(out) for p in out.rglob("*.parquet")):
        assert pq.read_table(out / path).equals(pq.read_table(tmp_path / "again" / path)), path


def test_failed_export_leaves_nothing(exported, tmp_path, monkeypatch):
    import narrated.demos.lerobot_export as lerobot

    source, _, _ = exported
    calls, copy = [], lerobot._copy_video_stream

    def broken(source_video, target, keyframe_interval=None):
        calls.append(target)
        if len(calls) == 2:
            raise LeRobotError("simulated failure of the second video")
        copy(source_video, target, keyframe_interval)

    monkeypatch.setattr(lerobot, "_copy_video_stream", broken)
    with pytest.raises(LeRobotError, match="simulated"):
        export(ExportConfig(data=source, out=tmp_path / "lr"))
    assert list(tmp_path.iterdir()) == []  # neither --out nor a staging folder


@pytest.mark.parametrize("damage, message", [
    ("version", "LeRobot v2.1 dataset; narrated reads LeRobot v3.0"),
    ("video", "video of episode 0 is missing"),
    ("task", "episode 1 has no task text"),
])
def test_bad_lerobot_input_is_one_line(exported, tmp_path, damage, message):
    _, out, _ = exported
    folder = shutil.copytree(out, tmp_path / "bad")
    if damage == "version":
        info = json.loads((folder / "meta" / "info.json").read_text())
        (folder / "meta" / "info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    elif damage == "video":
        (folder / "videos" / VIDEO_KEY / "chunk-000" / "file-000.mp4").unlink()
    else:
        path = folder / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
        table = pq.read_table(path)
        tasks = table["tasks"].to_pylist()
        tasks[1] = []
        pq.write_table(table.set_column(table.column_names.index("tasks"), "tasks", pa.array(tasks)), path)
    with pytest.raises(LeRobotError, match=message) as caught:
        ingest(IngestConfig(video=str(folder), out=tmp_path / "nvd"))
    assert "\n" not in str(caught.value) and isinstance(caught.value, DatasetError)
    assert not (tmp_path / "nvd").exists() and not list(tmp_path.glob(".nvd.*"))


def test_wrong_kind_of_folder_is_named(exported, tmp_path):
    source, out, _ = exported
    with pytest.raises(LeRobotError, match="is a LeRobot dataset already; .*narrated ingest"):
        export(ExportConfig(data=out, out=tmp_path / "x"))
    with pytest.raises(LeRobotError, match="is a narrated dataset, not a LeRobot one"):
        ingest(IngestConfig(video=str(source), out=tmp_path / "y"))
    assert list(tmp_path.iterdir()) == []


def test_keyframe_interval_reencodes_for_random_access(exported, tmp_path):
    import av

    from narrated.demos.format import read_video_frames

    source, out, _ = exported
    export(ExportConfig(data=source, out=tmp_path / "gop", keyframe_interval=2))
    data = NVDDataset(source)
    vid = data.video_ids[0]
    video = tmp_path / "gop" / "videos" / VIDEO_KEY / "chunk-000" / "file-000.mp4"
    with av.open(str(video)) as container:
        keyframes = [p.is_keyframe for p in container.demux(video=0) if p.size]
    assert len(keyframes) == data.episode(vid)["n_frames"] and sum(keyframes) == pytest.approx(len(keyframes) / 2, 1)
    again, original = list(read_video_frames(video)), list(data.read_frames(vid))
    assert len(again) == len(original)
    assert np.mean([np.abs(a.astype(int) - b).mean() for a, b in zip(again, original, strict=True)]) < 3
    with pytest.raises(ValueError, match="--keyframe-interval must be at least 1"):
        export(ExportConfig(data=source, out=tmp_path / "bad", keyframe_interval=0))
