import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from narrated.demos.format import FORMAT_VERSION, GRIPPER_COLUMNS, DatasetError, NVDDataset
from narrated.demos.generate import Config, generate_dataset, video_id


def test_round_trip(tiny_dataset_factory):
    root = tiny_dataset_factory()
    data = NVDDataset(root)
    assert data.info["format_version"] == FORMAT_VERSION
    assert data.video_ids == [video_id(0), video_id(1)]
    for vid in data.video_ids:
        episode = data.episode(vid)
        cues = data.narration(vid)
        assert len(cues) == len(episode["gt_demos"]) == 3
        assert all(a.end <= b.start + 1e-6 for a, b in zip(cues, cues[1:], strict=False))
        frames = list(data.read_frames(vid))
        assert len(frames) == episode["n_frames"] == data.video_frames(vid).num_rows
        assert frames[0].shape == (64, 64, 3)
        assert cues[-1].end == pytest.approx(episode["n_frames"] / data.fps, abs=1e-3)
        for demo, cue in zip(episode["gt_demos"], cues, strict=True):
            assert cue.text == demo["utterance"] and demo["success"]
    table = data.frames()
    assert {"video_id", "frame_index", "time", "boxes"} <= set(table.column_names)
    plain = {"video_id", "frame_index", "time", "boxes", *GRIPPER_COLUMNS}
    assert all(name.startswith("gt_") for name in set(table.column_names) - plain)
    state, command = (np.asarray(table[name].to_pylist()) for name in GRIPPER_COLUMNS)
    assert state.shape == command.shape == (table.num_rows, 4)
    assert set(np.unique(command[:, 3])) == {0.0, 1.0}  # the teacher grasps and releases
    closed = command[:, 3] == 1.0
    assert state[closed, 3].max() < state[~closed, 3].min()  # the fingers close when commanded
    moving = np.linalg.norm(np.diff(command[:, :3], axis=0), axis=1) > 1e-6
    assert 0 < moving.mean() < 1
    assert np.abs(state[:, :3] - command[:, :3]).max() < 0.05  # the arm follows the commands
    boxes = table["boxes"][0].as_py()
    assert boxes and {"object_id", "label", "x1", "y1", "x2", "y2"} <= set(boxes[0])


def test_same_seed_same_frames_table(tmp_path, tiny_dataset_factory):
    first = tiny_dataset_factory()
    config = Config(out=tmp_path / "again", videos=2, seed=0, min_demos=3, max_demos=3, image_size=64)
    generate_dataset(config, progress=False)
    assert pq.read_table(first / "frames.parquet").equals(pq.read_table(tmp_path / "again" / "frames.parquet"))


def test_resume_skips_finished_and_redoes_half_finished(tmp_path):
    config = Config(out=tmp_path / "d", videos=2, seed=5, min_demos=2, max_demos=2, image_size=48)
    generate_dataset(config, progress=False)
    reference = pq.read_table(tmp_path / "d" / "frames.parquet")
    # Interrupt video 1 half-way: its record gone, its mp4 left behind, a stray temp file.
    (tmp_path / "d" / "meta" / "episodes" / f"{video_id(6)}.json").unlink()
    (tmp_path / "d" / "frames" / f"{video_id(6)}.parquet").unlink()
    (tmp_path / "d" / "videos" / ".video_0000006.x.tmp.mp4").write_bytes(b"partial")
    summary = generate_dataset(config, progress=False)
    assert summary["skipped"] == 1 and summary["videos"] == 2
    assert pq.read_table(tmp_path / "d" / "frames.parquet").equals(reference)
    assert generate_dataset(config, progress=False)["skipped"] == 2



def test_a_retried_video_job_clears_what_its_killed_attempt_left(tmp_path):
    """A task retried mid-run (Ray re-runs a killed worker's task) removes its own video's temp files only."""
    from narrated.demos.generate import _worker_job

    config = Config(out=tmp_path / "d", videos=1, seed=5, min_demos=2, max_demos=2, image_size=48)
    root = tmp_path / "d"
    for folder in ("videos", "frames", "narration", "meta/episodes"):
        (root / folder).mkdir(parents=True)
    ours = root / "videos" / f".{video_id(5)}.x.tmp.mp4"
    another = root / "videos" / f".{video_id(6)}.y.tmp.mp4"  # a video another worker is writing now
    ours.write_bytes(b"partial")
    another.write_bytes(b"in progress")
    _worker_job((config, root, 5))
    assert not ours.exists() and another.exists()
    assert (root / "meta" / "episodes" / f"{video_id(5)}.json").is_file()


@pytest.fixture
def copy_of(tmp_path, tiny_dataset_factory):
    def make():
        target = tmp_path / "copy"
        shutil.copytree(tiny_dataset_factory(), target)
        return target

    return make


def test_missing_info_says_what_to_do(copy_of):
    root = copy_of()
    (root / "meta" / "info.json").unlink()
    with pytest.raises(DatasetError, match="info.json is missing.*narrated generate"):
        NVDDataset(root)


def test_other_version_is_refused(copy_of):
    root = copy_of()
    info = json.loads((root / "meta" / "info.json").read_text())
    info["format_version"] = 99
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="format version 99.*reads version"):
        NVDDataset(root)


def test_truncated_parquet_is_reported(copy_of):
    root = copy_of()
    data = (root / "frames.parquet").read_bytes()
    (root / "frames.parquet").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        NVDDataset(root).frames()


def test_corrupt_video_is_reported(copy_of):
    root = copy_of()
    (root / "videos" / f"{video_id(0)}.mp4").write_bytes(b"\x00" * 1000)
    with pytest.raises(DatasetError, match="cannot be decoded|corrupt"):
        list(NVDDataset(root).read_frames(video_id(0)))


def test_missing_folder():
    with pytest.raises(DatasetError, match="no such dataset folder"):
        NVDDataset("/nonexistent/nvd")


def test_audio_is_spoken_and_muxed(tmp_path):
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed")
    import subprocess
    import wave

    import imageio_ffmpeg

    config = Config(out=tmp_path / "a", videos=1, seed=3, min_demos=2, max_demos=2, image_size=32, audio=True)
    generate_dataset(config, progress=False)
    wav = tmp_path / "a" / "audio" / f"{video_id(3)}.wav"
    with wave.open(str(wav)) as clip:
        assert clip.getnframes() > clip.getframerate()
    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(tmp_path / "a" / "videos" / f"{video_id(3)}.mp4")],
        capture_output=True, text=True,
    )
    assert "Audio:" in probe.stderr


def test_workers_give_the_same_dataset(tmp_path, tiny_dataset_factory):
    config = Config(out=tmp_path / "w", videos=2, seed=0, min_demos=3, max_demos=3, image_size=64, workers=2)
    generate_dataset(config, progress=False)
    first = tiny_dataset_factory()
    assert pq.read_table(tmp_path / "w" / "frames.parquet").equals(pq.read_table(first / "frames.parquet"))
