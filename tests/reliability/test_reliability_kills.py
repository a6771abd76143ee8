"""Kill at random moments, resume, compare: `generate`, `finetune --resume` and `train-policy`'s checkpoints.

Each test kills its command (SIGKILL, no clean-up code runs) at random moments at least `KILLS` times. A
cycle starts on a fresh output folder and kills, resumes, kills... until a run finishes; after every kill
the folder must hold nothing half-written under a final name, and a finished cycle must equal an
uninterrupted run (generate: every file byte for byte; finetune: the weights, vocabulary and trainer state
byte for byte; train-policy: the resume checkpoint always loads and the run completes all its steps --
SB3's resume does not restore the environments' state, so its numbers are not compared).

Slow (4-8 min each on 2 cores): ``pytest -m slow tests/reliability/test_reliability_kills.py``; with
``NARRATED_KILL_LOG=FILE`` each test appends a JSON line: kills, cycles, the uninterrupted run's seconds,
the earliest kill moment, and where the kills landed ("before -> after" of each killed run).
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

KILLS = int(os.environ.get("NARRATED_KILLS", "20"))


def _files(root: Path, skip: tuple[str, ...] = ()) -> dict[str, str]:
    """SHA-256 of every file under `root` by relative path, leaving out names in `skip`."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name not in skip}


def _run(command: list[str], cwd: Path, kill_after: float | None) -> bool:
    """Run `command`; SIGKILL it after `kill_after` seconds. True if it was killed, False if it finished."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               start_new_session=True)
    try:
        _, err = process.communicate(timeout=kill_after)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # its worker processes too
        process.communicate()
        return True
    assert process.returncode == 0, err.decode()[-2000:]
    return False


def _timed(command: list[str], cwd: Path, marker: Path) -> tuple[float, float]:
    """Run `command` to the end; (its wall time, the moment `marker` first appeared) in seconds."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    began = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = None
    while process.poll() is None:
        if first is None and marker.exists():
            first = time.perf_counter() - began
        time.sleep(0.02)
    total = time.perf_counter() - began
    assert process.returncode == 0, f"{command} exited with {process.returncode}"
    return total, total if first is None else first


def _kill_cycles(command, out: Path, cwd: Path, reference_s: float, check_after_kill, compare, seed: int,
                 earliest_s: float | None = None) -> int:
    """Kill/resume cycles on fresh copies of `out` until `KILLS` kills happened; returns the kill count.

    Each kill comes at a moment drawn uniformly from [`earliest_s` (default 0.3 x the uninterrupted run),
    1.1 x the uninterrupted run]: `earliest_s` just before the first checkpoint puts the kills inside the
    work rather than in the imports. `check_after_kill(out)` checks the folder a kill left and returns a
    label of how far the run had got (e.g. "epoch 3"); "before -> after" of each killed run is counted in
    the log, to show where the kills landed."""
    rng = random.Random(seed)
    kills = cycles = 0
    landed: dict[str, int] = {}
    low = 0.3 * reference_s if earliest_s is None else min(earliest_s, reference_s)
    while kills < KILLS:
        cycles += 1
        if out.exists():
            shutil.rmtree(out)
        before = "nothing"
        for attempt in range(60):
            # Later kills of a cycle come later (x1.15 each), so a cycle ends even when a loaded machine makes
            # the start-up (imports, reading the data) take longer than the uninterrupted run did.
            if not _run(command, cwd, kill_after=rng.uniform(low, 1.1 * reference_s) * 1.15 ** attempt):
                break
            kills += 1
            after = check_after_kill(out)
            landed[f"{before} -> {after}"] = landed.get(f"{before} -> {after}", 0) + 1
            before = after
        else:
            raise AssertionError("60 kills in a row without finishing")
        _run(command, cwd, kill_after=None)  # a finished run re-run: nothing changes
        compare(out)
    if os.environ.get("NARRATED_KILL_LOG"):  # for the record: how many kills, in how many cycles
        with open(os.environ["NARRATED_KILL_LOG"], "a") as log:
            log.write(json.dumps({"command": command[-3:], "kills": kills, "cycles": cycles,
                                  "reference_s": round(reference_s, 1), "earliest_kill_s": round(low, 1),
                                  "landed": dict(sorted(landed.items())),
                                  "finished_cycles_compared": cycles}) + "\n")
    return kills


PY = [sys.executable, "-m", "narrated.cli"]


def test_generate_survives_kills(tmp_path):
    args = ["generate", "--videos", "3", "--min-demos", "2", "--max-demos", "2", "--image-size", "32"]
    began = time.perf_counter()
    _run([*PY, *args, "--out", "reference"], tmp_path, None)
    reference_s = time.perf_counter() - began
    skip = ("info.json",)  # holds the --out path; compared below without it
    expected = _files(tmp_path / "reference", skip)

    def check(out: Path) -> str:
        from narrated.demos.format import verify_video

        done = 0
        for video in (out / "videos").glob("*.mp4") if (out / "videos").is_dir() else []:
            record = out / "meta" / "episodes" / f"{video.stem}.json"
            if record.is_file():
                verify_video(video, json.loads(record.read_text())["n_frames"], (32, 32))
                done += 1
        for record in out.rglob("*.json"):
            json.loads(record.read_text())
        return f"{done} videos done"

    def compare(out: Path) -> None:
        assert _files(out, skip) == expected
        info, ref = (json.loads((root / "meta" / "info.json").read_text()) for root in (out, tmp_path / "reference"))
        info["config"].pop("out")
        ref["config"].pop("out")
        assert info == ref
        assert not [p for p in out.rglob("*") if ".tmp" in p.name]

    kills = _kill_cycles([*PY, *args, "--out", "killed"], tmp_path / "killed", tmp_path, reference_s, check, compare,
                         seed=1)
    assert kills >= KILLS


#: Epochs of the killed fine-tuning: an epoch of the tiny dataset is ~10 ms plus its checkpoint (~15 ms), so
#: 150 of them make the checkpointed training about half of a run (the rest: imports, reading the data).
FINETUNE_EPOCHS = 150


def test_finetune_resume_survives_kills(tmp_path, tiny_dataset):
    args = ["finetune", "--data", str(tiny_dataset), "--init", "None", "--epochs", str(FINETUNE_EPOCHS),
            "--no-progress", "--runs", str(tmp_path / "runs"), "--resume"]
    reference_s, first_checkpoint_s = _timed([*PY, *args, "--out", "reference"], tmp_path,
                                             tmp_path / "reference" / "trainer.json")
    kept = ("model.safetensors", "vocab.json", "trainer.safetensors")
    expected = {k: v for k, v in _files(tmp_path / "reference").items() if k in kept}
    assert len(expected) == 3

    def check(out: Path) -> str:
        from narrated.reward.checkpoint import load_checkpoint

        if (out / "config.json").is_file() or (out / ".commit").is_dir():
            load_checkpoint(out)  # recovers an interrupted save; raises if weights and record disagree
        trainer = out / "trainer.json"
        return f"epoch {json.loads(trainer.read_text())['epoch']}" if trainer.is_file() else "no checkpoint yet"

    def compare(out: Path) -> None:
        assert {k: v for k, v in _files(out).items() if k in kept} == expected
        assert json.loads((out / "trainer.json").read_text())["epoch"] == FINETUNE_EPOCHS

    kills = _kill_cycles([*PY, *args, "--out", "killed"], tmp_path / "killed", tmp_path, reference_s, check, compare,
                         seed=2, earliest_s=0.8 * first_checkpoint_s)
    assert kills >= KILLS


TRAIN = """
from pathlib import Path
from narrated.policy.train import Config, train
train(Config(timesteps=300, checkpoint_every=25, learning_starts=50, batch_size=16, progress=False,
             output=Path("{output}"), runs_dir=Path("runs"), eval_every=0, name="run"))
"""


def test_train_policy_checkpoints_survive_kills(tmp_path):
    from narrated.policy.train import load_resume, resume_folder

    began = time.perf_counter()
    _run([sys.executable, "-c", TRAIN.format(output="reference")], tmp_path, None)
    reference_s = time.perf_counter() - began

    def check(out: Path) -> str:
        folder = resume_folder(out / "run")
        if folder is None:
            return "no checkpoint yet"
        model = load_resume(folder, env=None, tensorboard_log=str(tmp_path / "tb"))  # loads, or raises
        return f"{model.num_timesteps // 100 * 100}+ steps"

    def compare(out: Path) -> None:
        from narrated.policy.checkpoint import load_policy

        model = load_resume(resume_folder(out / "run"), env=None, tensorboard_log=str(tmp_path / "tb"))
        assert model.num_timesteps >= 300
        load_policy(out / "run")
        assert not list((out / "run").glob(".resume.partial-*"))

    kills = _kill_cycles([sys.executable, "-c", TRAIN.format(output="killed")], tmp_path / "killed", tmp_path,
                         reference_s, check, compare, seed=3)
    assert kills >= KILLS
