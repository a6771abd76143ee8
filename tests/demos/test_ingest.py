"""`narrated ingest`: real narrated videos into the dataset format, and its one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
import wave
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from narrated.cli import main as cli_main
from narrated.demos.format import Cue, DatasetError, NVDDataset, write_video, write_vtt
from narrated.demos.ingest import Config, ingest, run

FPS = 10.0
N_FRAMES = 40  # 4 s
CUES = [
    Cue(0.2, 1.5, "I am putting the red cube in the box"),
    Cue(1.6, 2.6, "I am putting the red cube in the box"),  # a repeat: merged
    Cue(2.8, 3.9, "the duck goes next to the bowl"),  # unsupported relation: counted, not parsed
]


def tone_wav(path: Path, seconds: float, rate: int = 16000) -> Path:
    samples = (3000 * np.sin(2 * np.pi * 440 * np.arange(int(seconds * rate)) / rate)).astype(np.int16)
    with wave.open(str(path), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(samples.tobytes())
    return path


def make_video(path: Path, audio: bool = True, n_frames: int = N_FRAMES) -> Path:
    frames = [np.full((24, 32, 3), 8 * i % 256, dtype=np.uint8) for i in range(n_frames)]
    wav = tone_wav(path.with_suffix(".wav"), n_frames / FPS) if audio else None
    write_video(path, frames, FPS, audio_path=wav)
    return path


@pytest.fixture
def video(tmp_path) -> Path:
    return make_video(tmp_path / "kitchen demo.mp4")


@pytest.fixture
def transcript(tmp_path) -> Path:
    path = tmp_path / "narration.vtt"
    write_vtt(path, CUES)
    return path


def config(video: Path, out: Path, **changes) -> Config:
    return replace(Config(video=str(video), out=out), **changes)


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_ingest_with_vtt_writes_a_dataset(tmp_path, video, transcript):
    out = tmp_path / "real"
    summary = ingest(config(video, out, transcript=transcript))
    dataset = NVDDataset(out)
    (vid,) = dataset.video_ids
    assert vid == "kitchen_demo" == summary["video_id"]
    assert dataset.fps == FPS and dataset.info["has_ground_truth"] is False and dataset.info["split"] == "real"
    assert dataset.video_path(vid).read_bytes() == video.read_bytes()  # an mp4 is copied as is
    narration = dataset.narration(vid)
    assert [c.text for c in narration] == [c.text for c in CUES]
    assert narration[0].end == pytest.approx(CUES[1].start) and narration[-1].end == pytest.approx(4.0)  # extended
    frames = dataset.video_frames(vid)
    assert frames.num_rows == N_FRAMES == summary["n_frames"]
    assert frames.column_names == ["video_id", "frame_index", "time", "boxes"]
    assert not [name for name in frames.column_names if name.startswith("gt_")]
    assert frames["boxes"].to_pylist() == [[]] * N_FRAMES
    assert frames["frame_index"].to_pylist() == list(range(N_FRAMES))
    demos = dataset.episode(vid)["narration_segments"]
    assert len(demos) == 2 and summary["parsed"] == 1 and summary["unparsed"] == 1
    assert demos[0]["goal"] == {"subject": "red cube", "relation": "in", "object": "box"}
    assert demos[1]["goal"] is None and "next to" in demos[1]["parse_error"]
    assert len(demos[0]["negative_frames"]) == 3 and demos[0]["negative_frames"][0] == demos[0]["start_frame"]
    assert leftovers(tmp_path) == []


def test_ingest_srt_and_word_json(tmp_path, video):
    srt_path = tmp_path / "narration.srt"
    srt_path.write_text(
        "1\n00:00:00,200 --> 00:00:01,500\nput the duck on the book\n\n"
        "2\n00:00:02,000 --> 00:00:03,000\nthe ball is behind the mug\n",
        encoding="utf-8",
    )
    ingest(config(video, tmp_path / "from_srt", transcript=srt_path, extend=False))
    narration = NVDDataset(tmp_path / "from_srt").narration("kitchen_demo")
    assert narration == [Cue(0.2, 1.5, "put the duck on the book"), Cue(2.0, 3.0, "the ball is behind the mug")]

    words = [(0.3, 0.5, " Put"), (0.5, 0.7, " the"), (0.7, 1.0, " duck"), (1.0, 1.2, " on"), (1.2, 1.3, " the"),
             (1.3, 1.6, " book."), (2.0, 2.2, " Now"), (2.2, 2.4, " it's"), (2.4, 2.6, " done")]  # fmt: skip
    json_path = tmp_path / "words.json"
    segments = [
        {"start": 0.3, "end": 2.6, "text": "", "words": [{"start": s, "end": e, "word": w} for s, e, w in words]}
    ]
    json_path.write_text(json.dumps({"segments": segments}), encoding="utf-8")
    summary = ingest(config(video, tmp_path / "from_json", transcript=json_path))
    assert summary["cues"] == 2 and summary["parsed"] == 1


def test_non_mp4_video_is_reencoded(tmp_path, transcript):
    import imageio_ffmpeg

    mp4 = make_video(tmp_path / "clip.mp4")
    mkv = tmp_path / "clip.mkv"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(mp4), "-c", "copy", str(mkv)], check=True)
    ingest(config(mkv, tmp_path / "out", transcript=transcript))
    dataset = NVDDataset(tmp_path / "out")
    assert len(list(dataset.read_frames("clip"))) == N_FRAMES
    assert dataset.info["has_audio"] is True


def test_cli_registers_ingest(tmp_path, video, transcript, capsys):
    cli_main(["ingest", str(video), "--transcript", str(transcript), "--out", str(tmp_path / "cli")])
    assert "2 demonstrations, 1 parsed into goals, 1 skipped" in capsys.readouterr().out
    assert NVDDataset(tmp_path / "cli").video_ids == ["kitchen_demo"]


def test_run_turns_errors_into_one_line_exits(tmp_path, video):
    with pytest.raises(SystemExit) as exit_info:
        run(config(video, tmp_path / "out"))
    message = str(exit_info.value)
    assert message.startswith("narrated ingest: error: ") and "\n" not in message
    assert "--transcript FILE or --asr" in message


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    return path


SRT_A = "1\n00:00:00,000 --> 00:00:02,000\na\n\n"
BAD_TRANSCRIPTS = {
    "empty": ("empty.vtt", "WEBVTT\n\n", "no cues"),
    "overlapping": ("overlap.srt", SRT_A + "2\n00:00:01,000 --> 00:00:03,000\nb\n", "overlaps"),
    "out of order": (
        "order.srt",
        "1\n00:00:02,000 --> 00:00:03,000\nb\n\n2\n00:00:00,000 --> 00:00:01,000\na\n",
        "time order",
    ),
    "past the end": ("late.vtt", "WEBVTT\n\n00:00:01.000 --> 00:00:09.000\nthe cube is in the box\n", "video's end"),
    "non-UTF-8": ("latin1.srt", "1\n00:00:00,000 --> 00:00:01,000\ncubé\n".encode("latin-1"), "not UTF-8"),
}


@pytest.mark.parametrize("case", sorted(BAD_TRANSCRIPTS))
def test_bad_transcripts_leave_nothing_behind(tmp_path, video, case):
    name, content, fragment = BAD_TRANSCRIPTS[case]
    out = tmp_path / "out"
    with pytest.raises(DatasetError) as error:
        ingest(config(video, out, transcript=write(tmp_path, name, content)))
    assert fragment in str(error.value) and "\n" not in str(error.value)
    assert not out.exists() and leftovers(tmp_path) == []


def test_undecodable_video(tmp_path, transcript):
    broken = write(tmp_path, "broken.mp4", b"this is not a video")
    with pytest.raises(DatasetError) as error:
        ingest(config(broken, tmp_path / "out", transcript=transcript))
    message = str(error.value)
    assert "cannot be decoded" in message and "\n" not in message and "ffmpeg -i" in message
    assert not (tmp_path / "out").exists()


def test_missing_video(tmp_path, transcript):
    with pytest.raises(DatasetError, match="no such video file"):
        ingest(config(tmp_path / "nope.mp4", tmp_path / "out", transcript=transcript))


def test_asr_on_video_without_audio(tmp_path):
    silent = make_video(tmp_path / "silent.mp4", audio=False)
    with pytest.raises(DatasetError) as error:
        ingest(config(silent, tmp_path / "out", asr=True))
    assert "has no audio track" in str(error.value) and "--transcript" in str(error.value)
    assert not (tmp_path / "out").exists() and leftovers(tmp_path) == []


def test_existing_output_needs_overwrite(tmp_path, video, transcript):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="--overwrite"):
        ingest(config(video, out, transcript=transcript))
    assert (out / "keep.txt").read_text() == "mine"
    with pytest.raises(DatasetError, match="--overwrite only replaces a dataset"):  # as generate: not any folder
        ingest(config(video, out, transcript=transcript, overwrite=True))
    assert (out / "keep.txt").read_text() == "mine"
    (out / "keep.txt").unlink()
    ingest(config(video, out, transcript=transcript))
    ingest(config(video, out, transcript=transcript, overwrite=True))  # a dataset is replaced
    assert NVDDataset(out).video_ids == ["kitchen_demo"]
    assert leftovers(tmp_path) == []


def test_failure_while_writing_removes_the_staging_folder(tmp_path, video, transcript, monkeypatch):
    from narrated.demos import ingest as module

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(module, "frame_table", explode)
    with pytest.raises(OSError):
        ingest(config(video, tmp_path / "out", transcript=transcript))
    assert not (tmp_path / "out").exists() and leftovers(tmp_path) == []


def test_config_module_imports_cheaply():
    code = "import sys, narrated.demos.ingest; print(any(m in sys.modules for m in ('torch', 'faster_whisper', 'av')))"
    python = sys.executable
    assert subprocess.run([python, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
