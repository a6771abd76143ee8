"""`narrated generate`: simulate a dataset of narrated visual demonstrations (NVD).

Video ``k`` of a dataset made with ``--seed S`` is performed from seed ``S + k`` (its id is
``video_<S+k>``). Training datasets use seeds below `EVAL_SEED_BASE`; evaluation data (benchmarks,
test episodes) is drawn from seeds at or above it, so the two never share a scene.

Resumable: each video's files are written atomically and its episode record (``meta/episodes/<id>.json``)
last, so a video with a record is finished and skipped on a second run, and one without is redone.
The dataset-wide ``meta/episodes.jsonl``, ``frames.parquet`` and ``meta/info.json`` are assembled at
the end.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from rich.console import Console
from rich.markup import escape

from narrated import __version__
from narrated.atomic import atomic_path, write_json
from narrated.config.generate import Config
from narrated.demos.format import DatasetError, read_vtt, write_info, write_table
from narrated.demos.perform import (  # noqa: F401  (speak_cues, write_video_record importable from here as before)
    speak_cues,
    teacher_config,
    video_id,
    write_video_record,
)
from narrated.demos.video_io import VideoError, verify_video
from narrated.errors import PathError, flag, mask_secrets
from narrated.executors import Resources, make_executor
from narrated.progressbar import bar
from narrated.seeds import EVAL_SEED_BASE  # noqa: F401  (re-exported)
from narrated.sim import TabletopScene
from narrated.sim.camera import Camera
from narrated.storage import is_remote, local_folder, open_store


def run(config: Config) -> None:
    """Generate the dataset and print a summary."""
    summary = generate_dataset(config)
    Console().print(
        f"[bold]{escape(mask_secrets(str(config.out)))}[/]: {summary['videos']} videos, "
        f"{summary['demonstrations']} demonstrations, "
        f"{summary['frames']} frames; {summary['success_rate']:.1%} end in the narrated relation "
        f"({summary['failed']} failed, {summary['dropped']} dropped after re-planning, "
        f"{summary['replanned']} re-planned); {summary['skipped']} videos already done"
    )
    if summary.get("redone"):
        Console().print(f"{len(summary['redone'])} finished videos were damaged and were made again "
                        f"(first: {summary['redone'][0]})", markup=False)


def generate_dataset(config: Config, progress: bool = True) -> dict[str, Any]:
    """Generate (or finish) a dataset folder; returns counts and the success rate of the teacher."""
    if config.audio and shutil.which("espeak-ng") is None:
        raise RuntimeError("--audio needs espeak-ng: install it (Debian: apt-get install espeak-ng)")

    if is_remote(config.out):
        return _generate_to_store(config, progress)
    root = local_folder(config.out)
    claim_folder(root, config)
    _remove_stale(root)
    (root / "meta" / "episodes").mkdir(parents=True, exist_ok=True)
    seeds = [config.seed + k for k in range(config.videos)]
    damaged = {s: problem for s in seeds if (problem := _damage(root, video_id(s), config)) is not None}
    for s in damaged:  # its "done" mark goes first: a kill while it is made again leaves it to be redone
        (root / "meta" / "episodes" / f"{video_id(s)}.json").unlink()
    todo = [s for s in seeds if not _is_done(root, video_id(s), config.audio)]
    jobs = [(config, root, s) for s in todo]
    with make_executor(config.executor, config.workers, config.ray_address) as executor:
        for _ in bar(executor.map(_worker_job, jobs, Resources(cpus=1)), total=len(jobs), desc="videos",
                      disable=not progress):
            pass
    _remove_stale(root)  # what a killed (and retried) attempt left behind
    episodes = [json.loads((root / "meta" / "episodes" / f"{video_id(s)}.json").read_text()) for s in seeds]
    _assemble(root, episodes)
    write_info(root, _info(config))
    return {**_summary(episodes, len(seeds) - len(todo)), "redone": list(damaged.values())}


def _summary(episodes: list[dict[str, Any]], skipped: int) -> dict[str, Any]:
    demos = [d for e in episodes for d in e["gt_demos"]]
    successes = sum(d["success"] for d in demos)
    return {
        "videos": len(episodes),
        "demonstrations": len(demos),
        "frames": sum(e["n_frames"] for e in episodes),
        "success_rate": successes / max(1, len(demos)),
        "failed": len(demos) - successes,
        "dropped": sum(e["dropped_demos"] for e in episodes),
        "replanned": sum(d["plan_attempts"] > 1 for d in demos),
        "skipped": skipped,
    }


#: Settings that decide what the videos are; one dataset folder holds videos of one setting only.
SETTINGS = ("seed", "image_size", "fps", "split", "min_demos", "max_demos", "beside_distance", "beside_spread",
            "audio")
#: Settings of how a run is carried out, not of what it makes: left out of ``meta/info.json``.
RUN_ONLY = ("workers", "executor", "ray_address", "storage_options")
#: What `narrated generate` writes into a dataset folder (all that `--overwrite` deletes).
DATASET_ENTRIES = ("meta", "videos", "narration", "audio", "frames", "frames.parquet")


def claim_folder(root: Path, config: Config) -> None:
    """Record this run's `SETTINGS` in ``meta/settings.json``, or refuse a folder made with other settings.

    Raises:
        narrated.errors.PathError: --out holds other files, or a dataset made with other settings (and
            not `Config.overwrite`).
    """
    wanted = json.loads(json.dumps({k: getattr(config, k) for k in SETTINGS}))
    previous = _previous_settings(root)
    if previous is None and root.is_dir() and any(p.name not in DATASET_ENTRIES for p in root.iterdir()):
        raise PathError(f"--out {root} holds files that are not a narrated dataset; choose an empty or new folder")
    differing = [k for k in SETTINGS if previous is not None and k in previous and previous[k] != wanted[k]]
    if differing and not config.overwrite:
        changes = ", ".join(f"{flag(k)} {previous[k]!r} -> {wanted[k]!r}" for k in differing)
        raise PathError(f"--out {root} holds a dataset made with other settings ({changes}); choose another --out, "
                        "re-run with the old settings to resume, or pass --overwrite to delete it")
    if differing:
        for name in DATASET_ENTRIES:
            path = root / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    write_json(root / "meta" / "settings.json", wanted)


def _previous_settings(root: Path) -> dict[str, Any] | None:
    for path, key in ((root / "meta" / "settings.json", None), (root / "meta" / "info.json", "config")):
        if path.is_file():
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError):
                continue
            data = data.get(key, {}) if key else data
            return data if isinstance(data, dict) else None
    return {} if (root / "meta").is_dir() else None



def _video_files(vid: str, audio: bool) -> list[str]:
    """The files of one finished video, relative to the dataset folder, its episode record last."""
    audio_files = [f"audio/{vid}.wav"] if audio else []
    return [f"narration/{vid}.vtt", *audio_files, f"videos/{vid}.mp4", f"frames/{vid}.parquet",
            f"meta/episodes/{vid}.json"]


def _is_done(root: Path, vid: str, audio: bool) -> bool:
    return all((root / rel).is_file() for rel in _video_files(vid, audio))


def _damage(root: Path, vid: str, config: Config) -> str | None:
    """What is wrong with finished video `vid` (all its files there), or None if it is intact or not finished.

    A rerun skips a finished video, so it must not take a damaged one (a truncated mp4, a cut record) as done:
    the record must parse and name `vid` with its frame count, the mp4 decode to that many frames of
    ``--image-size``, the frame table hold that many rows and the narration read as WebVTT. Costs two ffmpeg
    calls per finished video.
    """
    if not _is_done(root, vid, config.audio):
        return None
    record_path = root / "meta" / "episodes" / f"{vid}.json"
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
        n_frames = record["n_frames"]
        if record["video_id"] != vid or isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1:
            raise ValueError("not this video's record")
    except (UnicodeDecodeError, ValueError, KeyError, TypeError):
        return f"{record_path.relative_to(root)} does not parse"
    try:
        verify_video(root / "videos" / f"{vid}.mp4", n_frames, (config.image_size, config.image_size))
        rows = pq.read_metadata(root / "frames" / f"{vid}.parquet").num_rows
        read_vtt(root / "narration" / f"{vid}.vtt")
    except (VideoError, DatasetError, pa.ArrowException) as error:
        return " ".join(str(error).split())[:200]
    if rows != n_frames:
        return f"frames/{vid}.parquet has {rows} rows, not {n_frames}"
    return None


def _remove_stale(root: Path, vid: str | None = None) -> None:
    """Delete the temporary files of atomic writes that a kill cut short (of video `vid` only, if given)."""
    for stale in root.rglob(f".{vid}.*.tmp*" if vid else ".*.tmp*"):
        stale.unlink(missing_ok=True)


def _worker_job(job) -> None:
    config, root, seed = job
    if isinstance(root, str):  # a store URL: make the video in a scratch folder, then upload it
        return _store_job(config, root, seed)

    _remove_stale(root, video_id(seed))  # a retried task clears what its killed attempt left

    # A fresh physics client per video: body ids and physics then depend on the seed alone, not on
    # which worker ran which videos before, so resumed and parallel runs give the same files.
    with TabletopScene(image_size=(config.image_size, config.image_size)) as scene:
        write_video_record(scene, config, root, seed)


def _store_job(config: Config, url: str, seed: int) -> None:
    """Make video `seed` in a local scratch folder and upload its files atomically, the record last."""
    store = open_store(url, config.storage_options)
    with tempfile.TemporaryDirectory(prefix="narrated-video-") as scratch:
        _worker_job((config, Path(scratch), seed))
        for rel in _video_files(video_id(seed), config.audio):
            store.put(Path(scratch) / rel, rel)


def _generate_to_store(config: Config, progress: bool) -> dict[str, Any]:
    """`generate_dataset` for a store URL: the workers upload each video; the dataset-wide files are
    assembled here in a scratch folder from the uploaded records and frame tables, then uploaded."""
    store = open_store(config.out, config.storage_options)
    seeds = [config.seed + k for k in range(config.videos)]
    with tempfile.TemporaryDirectory(prefix="narrated-generate-") as scratch:
        staging = Path(scratch)
        _claim_store(store, config, staging)
        files = store.files()
        store.remove_stale(files)
        todo = [s for s in seeds if not set(_video_files(video_id(s), config.audio)) <= files]
        jobs = [(config, config.out, s) for s in todo]
        with make_executor(config.executor, config.workers, config.ray_address) as executor:
            for _ in bar(executor.map(_worker_job, jobs, Resources(cpus=1)), total=len(jobs), desc="videos",
                          disable=not progress):
                pass
        for s in seeds:
            for rel in (f"meta/episodes/{video_id(s)}.json", f"frames/{video_id(s)}.parquet"):
                store.get(rel, staging / rel)
        episodes = [json.loads((staging / "meta" / "episodes" / f"{video_id(s)}.json").read_text()) for s in seeds]
        _assemble(staging, episodes)
        write_info(staging, _info(config))
        for rel in ("meta/episodes.jsonl", "frames.parquet", "meta/info.json"):
            store.put(staging / rel, rel)
    return _summary(episodes, len(seeds) - len(todo))


def _claim_store(store, config: Config, staging: Path) -> None:
    """`claim_folder` for a store: the store's settings are checked in `staging`; --overwrite deletes there."""
    files = store.files()
    names = {rel.split("/", 1)[0] for rel in files}
    if "meta" not in names and names - set(DATASET_ENTRIES):
        raise PathError(f"--out {config.out} holds files that are not a narrated dataset; choose an empty or new "
                        "folder")
    for rel in ("meta/settings.json", "meta/info.json"):
        if rel in files:
            store.get(rel, staging / rel)
    previous = _previous_settings(staging)
    try:
        claim_folder(staging, config)
    except PathError as error:
        raise PathError(str(error).replace(str(staging), str(config.out))) from None
    wanted = json.loads(json.dumps({k: getattr(config, k) for k in SETTINGS}))
    if previous and any(k in previous and previous[k] != wanted[k] for k in SETTINGS):  # --overwrite
        for name in DATASET_ENTRIES:
            store.remove(name)
    store.put(staging / "meta" / "settings.json", "meta/settings.json")





def _assemble(root: Path, episodes: list[dict[str, Any]]) -> None:
    with atomic_path(root / "meta" / "episodes.jsonl") as tmp:
        tmp.write_text("".join(json.dumps(e, sort_keys=True) + "\n" for e in episodes), encoding="utf-8")
    tables = [pq.read_table(root / "frames" / f"{e['video_id']}.parquet") for e in episodes]
    write_table(root / "frames.parquet", pa.concat_tables(tables))


def _info(config: Config) -> dict[str, Any]:
    camera = Camera(config.image_size, config.image_size)
    return {
        "generator": "narrated generate",
        "narrated_version": __version__,
        "fps": config.fps,
        "image_size": [config.image_size, config.image_size],
        "camera": {
            "eye": list(camera.eye),
            "target": list(camera.target),
            "up": list(camera.up),
            "fov_deg": camera.fov,
            "intrinsics": camera.intrinsics.tolist(),
        },
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()
                   if k not in RUN_ONLY},
        "teacher": asdict(teacher_config(config)),
        "seed": config.seed,
        "split": config.split,
        "has_audio": config.audio,
        "has_ground_truth": True,
    }
