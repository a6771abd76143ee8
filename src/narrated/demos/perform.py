"""One video of `narrated generate`: performed by the scripted teacher in a scene, written as its files.

``narration/<id>.vtt``, ``videos/<id>.mp4`` (with ``audio/<id>.wav`` muxed in, with --audio),
``frames/<id>.parquet`` and, last, its episode record ``meta/episodes/<id>.json`` (see
`narrated.demos.format`). The dataset around the videos is `narrated.demos.generate`'s.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from narrated.config.generate import Config


def video_id(seed: int) -> str:
    """The id of the video performed from `seed`."""
    return f"video_{seed:07d}"


def teacher_config(config: Config):
    """The `narrated.sim.teacher.TeacherConfig` of a generate config (its None fields: the teacher's defaults)."""
    from narrated.sim.teacher import TeacherConfig

    return TeacherConfig(**config.teacher_overrides())


def write_video_record(scene, config: Config, root: Path, seed: int) -> dict[str, Any]:
    """Perform one video in `scene` and write its mp4, WebVTT, frame table (and audio), then its record."""
    import numpy as np

    from narrated.atomic import write_json
    from narrated.demos.format import Cue, write_table, write_vtt
    from narrated.demos.video_io import write_video
    from narrated.sim.teacher import Teacher

    vid = video_id(seed)
    teacher = Teacher(scene, teacher_config(config))
    rng = np.random.default_rng(seed)
    frames = []
    rows = []
    for frame in teacher.perform(rng):
        frames.append(frame.rgb)
        rows.append(frame)
    fps = config.fps
    cues = [Cue(d.start_frame / fps, (d.end_frame + 1) / fps, d.utterance) for d in teacher.demonstrations]
    write_vtt(root / "narration" / f"{vid}.vtt", cues)
    audio_path = None
    if config.audio:
        audio_path = root / "audio" / f"{vid}.wav"
        speak_cues(cues, len(frames) / fps, audio_path, seed)
    write_video(root / "videos" / f"{vid}.mp4", frames, fps, audio_path=audio_path)
    write_table(root / "frames" / f"{vid}.parquet", _frame_table(vid, rows, scene, fps))
    objects = [
        {"object_id": h, "name": o.name, "color": o.color, "label": o.label, "kind": o.spec.kind}
        for h, o in scene.objects.items()
    ]
    record = {
        "video_id": vid,
        "seed": seed,
        "n_frames": len(frames),
        "fps": fps,
        "objects": objects,
        "dropped_demos": teacher.dropped,
        "gt_demos": [asdict(d) for d in teacher.demonstrations],
    }
    write_json(root / "meta" / "episodes" / f"{vid}.json", record)
    return record


def _frame_table(vid: str, frames, scene, fps: float):
    import pyarrow as pa

    from narrated.demos.format import box_struct_type

    labels = {h: o.label for h, o in scene.objects.items()}
    pose_fields = ("x", "y", "z", "qx", "qy", "qz", "qw")
    pose_type = pa.struct([("object_id", pa.int32())] + [(k, pa.float32()) for k in pose_fields])
    columns = {
        "video_id": pa.array([vid] * len(frames), pa.string()),
        "frame_index": pa.array([f.index for f in frames], pa.int32()),
        "time": pa.array([f.index / fps for f in frames], pa.float32()),
        "boxes": pa.array(
            [
                [{"object_id": h, "label": labels[h], "x1": b[0], "y1": b[1], "x2": b[2], "y2": b[3]}
                 for h, b in sorted(f.boxes.items())]
                for f in frames
            ],
            pa.list_(box_struct_type()),
        ),
        "gripper_state": pa.array([f.gripper_state for f in frames], pa.list_(pa.float32(), 4)),
        "gripper_command": pa.array([f.gripper_command for f in frames], pa.list_(pa.float32(), 4)),
        "gt_demo_index": pa.array([f.demo_index for f in frames], pa.int32()),
        "gt_poses": pa.array(
            [
                [dict(zip(("object_id", "x", "y", "z", "qx", "qy", "qz", "qw"), (h, *pose), strict=True))
                 for h, pose in sorted(f.gt_poses.items())]
                for f in frames
            ],
            pa.list_(pose_type),
        ),
        "gt_relations": pa.array([list(f.gt_relations) for f in frames], pa.list_(pa.string())),
    }
    return pa.table(columns)


def speak_cues(cues, duration: float, path: Path, seed: int, rate: int = 16000) -> None:
    """Speak each cue with espeak-ng and lay the speech at the cue's start time into one mono wav."""
    import wave

    import numpy as np

    from narrated.atomic import atomic_path

    track = np.zeros(int(np.ceil(duration * rate)) + 1, dtype=np.int16)
    voices = ("en-us", "en-gb", "en-us+m3")
    with tempfile.TemporaryDirectory() as scratch:
        for index, cue in enumerate(cues):
            clip_path = Path(scratch) / f"{index}.wav"
            voice = voices[(seed + index) % len(voices)]
            subprocess.run(
                ["espeak-ng", "-v", voice, "-s", "165", "-w", str(clip_path), cue.text],
                check=True, capture_output=True,
            )
            speech = _read_wav_mono(clip_path, rate)
            start = int(cue.start * rate)
            end = min(len(track), start + len(speech))
            track[start:end] = speech[: end - start]
    with atomic_path(path) as tmp, wave.open(str(tmp), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(track.tobytes())


def _read_wav_mono(path: Path, rate: int):
    import wave

    import numpy as np

    with wave.open(str(path), "rb") as clip:
        data = np.frombuffer(clip.readframes(clip.getnframes()), dtype=np.int16)
        source_rate = clip.getframerate()
        if clip.getnchannels() > 1:
            data = data.reshape(-1, clip.getnchannels())[:, 0]
    if source_rate != rate:
        positions = np.linspace(0, len(data) - 1, int(len(data) * rate / source_rate))
        data = np.interp(positions, np.arange(len(data)), data.astype(np.float32)).astype(np.int16)
    return data
