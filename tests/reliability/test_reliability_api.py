"""Faults of the environment (full or read-only disk, permissions), the public API's argument checks, and the
state the commands leave behind (atomic resume files, stage caches that survive a copy, a refused re-run)."""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from reliability_harness import assert_nothing_half_written, assert_one_line_error

# ------------------------------------------------------------------------------ OS errors through the CLI

OS_FAULTS = {
    "disk-full": (errno.ENOSPC, "No space left on device; the disk is full"),
    "read-only": (errno.EROFS, "Read-only file system; the file system is read-only"),
    "permission": (errno.EACCES, "Permission denied; permission denied"),
    "not-a-folder": (errno.ENOTDIR, "Not a directory; a part of that path is a file"),
    "quota": (errno.EDQUOT, "the disk quota is used up"),
}


@pytest.mark.parametrize("fault", OS_FAULTS)
def test_os_errors_while_writing_are_one_line_and_leave_no_temp_files(fault, cli, paths, tmp_path, monkeypatch):
    number, message = OS_FAULTS[fault]
    real_replace = os.replace

    def failing_replace(source, target, *args, **kwargs):
        if str(target).endswith(".vtt"):
            raise OSError(number, os.strerror(number), str(target))
        return real_replace(source, target, *args, **kwargs)

    monkeypatch.setattr(os, "replace", failing_replace)
    outcome = cli(["ingest", paths["video"], "--transcript", paths["vtt"], "--out", "ing"])
    assert_one_line_error(outcome, "ingest", 1, message)
    assert not (tmp_path / "work" / "ing").exists()
    assert_nothing_half_written(tmp_path)


def test_keyboard_interrupt_is_one_line(cli, monkeypatch):
    import narrated.demos.generate as generate

    def interrupted(config, progress=True):
        raise KeyboardInterrupt

    monkeypatch.setattr(generate, "generate_dataset", interrupted)
    outcome = cli(["generate", "--out", "ds", "--videos", "1"])
    assert_one_line_error(outcome, "generate", 130, "interrupted; run the same command again")


def test_a_full_disk_under_ffmpeg_is_reported_as_a_full_disk(tmp_path, monkeypatch):
    import narrated.demos.video_io as video_io

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage._replace(free=0))
    with pytest.raises(OSError) as error:
        video_io._encoder_failed(tmp_path / "v.mp4", tmp_path / "tmp.mp4", BrokenPipeError(32, "Broken pipe"))
    assert error.value.errno == errno.ENOSPC


def _mp4_without_index(monkeypatch, tmp_path) -> None:
    """What a full disk does to an encode: ffmpeg cannot write the mp4's index, imageio-ffmpeg does not say so, and
    only the decode check fails; the disk then has no room left."""
    import narrated.demos.video_io as video_io

    def undecodable(path, n_frames, size, name=None):
        raise video_io.VideoError(f"{name}: the encoded video cannot be decoded (moov atom not found); nothing was "
                                  "kept (frames must be (H, W, 3) uint8 with even H and W)")

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(video_io, "verify_video", undecodable)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage._replace(free=4096))


DISK_FULL = "No space left on device; the disk is full: free some space"


@pytest.mark.parametrize("argv", [
    ["generate", "--out", "ds", "--videos", "1", "--min-demos", "1", "--max-demos", "1", "--image-size", "32"],
    ["instruct", "put the duck in the red box", "--video", "roll.mp4", "--no-detector"],
], ids=["generate", "instruct-video"])
def test_a_full_disk_under_video_encoding_is_the_disk_full_line(argv, cli, tmp_path, monkeypatch):
    _mp4_without_index(monkeypatch, tmp_path)
    outcome = cli(argv)
    assert outcome.code == 1 and "Traceback" not in outcome.err, outcome.err
    lines = [line for line in outcome.lines if line.startswith("narrated ")]  # (generate's progress bar aside)
    assert len(lines) == 1 and DISK_FULL in lines[0] and "frames must be" not in lines[0], outcome.err
    assert not list((tmp_path / "work").rglob("*.mp4")) and not list((tmp_path / "work").rglob(".*.tmp*"))


@pytest.fixture
def tiny_disk(tmp_path):
    """A 160 KiB tmpfs (root only: skipped where mount is not allowed), filled to 24 KiB free; yields (its folder,
    the filler file)."""
    import subprocess

    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        filler = disk / "filler"
        filler.write_bytes(b"\0" * (136 * 1024))
        yield disk, filler
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_really_full_disk_under_generate_is_the_disk_full_line_and_a_rerun_completes(tiny_disk, cli):
    disk, filler = tiny_disk
    argv = ["generate", "--out", str(disk / "ds"), "--videos", "1", "--min-demos", "1", "--max-demos", "1",
            "--image-size", "128"]
    outcome = cli(argv)
    lines = [line for line in outcome.lines if line.startswith("narrated ")]
    assert outcome.code == 1 and len(lines) == 1 and DISK_FULL in lines[0], outcome.err
    assert not list((disk / "ds").rglob("*.mp4")) and not list((disk / "ds").rglob(".*.tmp*"))
    filler.unlink()
    assert cli(argv).code == 0
    assert (disk / "ds" / "meta" / "info.json").is_file()


def test_a_video_that_does_not_encode_never_takes_its_name(tmp_path):
    from narrated.demos.format import VideoError, write_video

    with pytest.raises(VideoError, match="nothing was kept") as error:
        write_video(tmp_path / "v.mp4", [np.zeros((33, 33, 3), np.uint8)] * 3, 10.0)  # odd: x264 refuses it
    assert "\n" not in str(error.value)
    assert not (tmp_path / "v.mp4").exists()
    assert_nothing_half_written(tmp_path)


# ------------------------------------------------------------------------------ API argument checks


@pytest.mark.parametrize(("args", "error", "message"), [
    ((None, "in", "box"), TypeError, "Goal.subject must be a str"),
    (("duck", 3, "box"), TypeError, "Goal.relation must be a str"),
    (("duck", "in", ["box"]), TypeError, "Goal.object must be a str"),
    (("duck", "under", "box"), ValueError, "unsupported relation 'under'"),
    (("", "in", "box"), ValueError, "non-empty subject"),
], ids=["subject-none", "relation-int", "object-list", "relation-unknown", "subject-empty"])
def test_goal_checks_its_fields(args, error, message):
    from narrated.goals import Goal

    with pytest.raises(error, match=message):
        Goal(*args)


@pytest.fixture(scope="module")
def detector():
    from narrated.reward.detector import RewardDetector

    return RewardDetector.load()


SENTENCE = "the duck is in the red box"


def _detections():
    from narrated.detect.base import Detection

    return [Detection("white duck", (10, 10, 14, 14)), Detection("red box", (8, 8, 20, 20))]


@pytest.mark.parametrize(("call", "error", "message"), [
    (lambda d: d.score("view.png", SENTENCE), TypeError, "not the path 'view.png'"),
    (lambda d: d.score(Path("view.png"), SENTENCE), TypeError, "not the path"),
    (lambda d: d.score([1, 2], SENTENCE, image_size=(64, 64)), TypeError, "Detection objects, not int"),
    (lambda d: d.reward([], 42, image_size=(64, 64)), TypeError, "sentence must be a str or a narrated.Goal"),
    (lambda d: d.score_boxes(SENTENCE, (1, 1, 5, 5), (2, 2, 9, 9), (math.inf, 64)), ValueError, "finite positive"),
    (lambda d: d.score_boxes(SENTENCE, (1, 1, 5, 5), (2, 2, 9, 9), (0, 64)), ValueError, "finite positive"),
    (lambda d: d.score_boxes(SENTENCE, (1, 1, 5, 5), (2, 2, 9, 9), "64x64"), ValueError, "image_size must be"),
    (lambda d: d.score_boxes(SENTENCE, (1, 1, math.nan, 5), (2, 2, 9, 9), (64, 64)), ValueError, "NaN or infinity"),
    (lambda d: d.score_boxes(SENTENCE, (5, 5, 1, 1), (2, 2, 9, 9), (64, 64)), ValueError, "zero or negative area"),
    (lambda d: d.score_boxes(SENTENCE, (1, 1, 500, 5), (2, 2, 9, 9), (64, 64)), ValueError, "outside the 64.0x64.0"),
    (lambda d: d.score_boxes("", (1, 1, 5, 5), (2, 2, 9, 9), (64, 64)), ValueError, "cannot parse"),
    (lambda d: d.score_boxes(None, (1, 1, 5, 5), (2, 2, 9, 9), (64, 64)), TypeError, "sentence must be a str"),
    (lambda d: d.threshold(7), TypeError, "sentence must be a str or a narrated.Goal, not int"),
    (lambda d: d.relation_embedding([SENTENCE]), TypeError, "sentence must be a str or a narrated.Goal, not list"),
    (lambda d: d.score(_detections(), SENTENCE), TypeError, "has no image: give image_size="),
    (lambda d: d.reward(_detections(), SENTENCE, image_size="64"), ValueError, "got the string '64'"),
], ids=["path-str", "path-obj", "list-of-ints", "sentence-int", "size-inf", "size-zero", "size-text", "box-nan",
        "box-reversed", "box-outside", "sentence-empty", "sentence-none", "threshold-int", "embedding-list",
        "list-view-no-size", "size-string"])
def test_reward_detector_checks_its_arguments(detector, call, error, message):
    from narrated.errors import NarratedError

    with pytest.raises(error, match=message) as raised:
        call(detector)
    assert "\n" not in str(raised.value)
    if error is ValueError:
        assert isinstance(raised.value, NarratedError)  # one line through the CLI, too


@pytest.mark.parametrize("action", [7, -1, 2.5, "left", None])
def test_env_refuses_invalid_actions(action):
    from narrated.policy.envs.place import PlaceObjectEnv

    env = PlaceObjectEnv(obs_mode="object", split="seen")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="invalid action"):
            env.step(action)
    finally:
        env.close()


@pytest.mark.parametrize("weights", [(math.nan, 1, 1, 1, 1, 1), (math.inf, 1, 1, 1, 1, 1)], ids=["nan", "inf"])
def test_env_refuses_non_finite_relation_weights(weights):
    import gymnasium as gym

    import narrated.policy.envs  # noqa: F401  (registers the envs)

    with pytest.raises(ValueError, match="finite non-negative numbers"):
        gym.make("narrated/PlaceRelation-v0", relation_weights=weights)


def test_env_refuses_no_synthesis_samples():
    from narrated.policy.envs.place import PlaceObjectEnv

    with pytest.raises(ValueError, match="synthesis_samples must be at least 1, got 0"):
        PlaceObjectEnv(synthesis_samples=0)


def test_word_times_are_checked():
    from narrated.demos.transcripts import TranscriptError, parse_word_json

    def words(*items):
        return json.dumps({"words": [{"word": w, "start": s, "end": e} for w, s, e in items]})

    for text, message in [
        (words(("put", 0.0, 0.2), ("it", -1.0, 0.4)), "times must be finite and at least 0 s"),
        (words(("put", 0.0, 0.2), ("it", 0.5, 0.3)), "ends (0.3 s) before it starts"),
        (words(("put", 1.0, 1.2), ("it", 0.5, 0.7)), "list words in time order"),
        ('{"words": [{"word": "a", "start": NaN, "end": 1}]}', "times must be finite"),
    ]:
        with pytest.raises(TranscriptError, match=message.replace("(", r"\(").replace(")", r"\)")):
            parse_word_json(text)


# ------------------------------------------------------------------------------ checkpoints and state


def test_a_reward_checkpoint_is_not_a_policy(tmp_path):
    from narrated.policy.checkpoint import PolicyCheckpointError, load_policy
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    with pytest.raises(PolicyCheckpointError, match="is not a policy checkpoint"):
        load_policy(DEFAULT_CHECKPOINT)
    with pytest.raises(PolicyCheckpointError, match="no config.json"):
        load_policy(tmp_path)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(PolicyCheckpointError, match="not valid JSON"):
        load_policy(tmp_path)


def test_a_reward_checkpoint_loader_names_what_it_was_given(tmp_path):
    from narrated.policy.instruct import DEFAULT_POLICY
    from narrated.reward.checkpoint import CheckpointError, load_checkpoint
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    with pytest.raises(CheckpointError, match="is a policy checkpoint .*not a reward checkpoint"):
        load_checkpoint(DEFAULT_POLICY)
    (tmp_path / "config.json").write_text("null")
    with pytest.raises(CheckpointError, match="holds null, not a JSON object"):
        load_checkpoint(tmp_path)
    lie = tmp_path / "lie"
    shutil.copytree(DEFAULT_CHECKPOINT, lie)
    config = json.loads((lie / "config.json").read_text())
    config["model"]["embed_dim"] += 8  # the record no longer fits the weights
    (lie / "config.json").write_text(json.dumps(config))
    with pytest.raises(CheckpointError, match="do not fit the model in config.json") as error:
        load_checkpoint(lie)
    assert "\n" not in str(error.value) and len(str(error.value)) < 500  # torch lists every mismatch


def _diverged(source: Path, folder: Path, value: float, record: bool) -> str:
    """Copy checkpoint `source` to `folder` with one value of its first floating tensor set to `value` (as a
    diverged run saves it; with `record`, config.json's SHA-256 agrees); returns that tensor's name."""
    import hashlib

    from safetensors.torch import load_file, save_file

    shutil.copytree(source, folder)
    state = load_file(str(folder / "model.safetensors"))
    name = next(n for n, t in state.items() if t.is_floating_point() and t.numel() > 1)
    state[name].view(-1)[1] = value
    save_file(state, str(folder / "model.safetensors"), metadata={"format": "narrated-relation-module"})
    if record:
        config = json.loads((folder / "config.json").read_text())
        config["sha256"]["model.safetensors"] = hashlib.sha256((folder / "model.safetensors").read_bytes()).hexdigest()
        (folder / "config.json").write_text(json.dumps(config))
    return name


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_reward_weights_are_refused_at_load_naming_the_tensor(value, cli, paths, tmp_path):
    from narrated.reward.checkpoint import CheckpointError, load_checkpoint
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    bad = tmp_path / "diverged"
    name = _diverged(DEFAULT_CHECKPOINT, bad, value, record=True)
    with pytest.raises(CheckpointError, match=rf"tensor '{name}' has 1 of \d+ values NaN or infinite"):
        load_checkpoint(bad)
    outcome = cli(["finetune", "--data", paths["data"], "--init", str(bad), "--out", "ft", "--epochs", "1"])
    assert_one_line_error(outcome, "finetune", 2, f"model.safetensors: tensor '{name}' has 1 of")


@pytest.mark.parametrize("value", [math.nan, math.inf], ids=["nan", "inf"])
def test_non_finite_policy_weights_are_refused_at_load_naming_the_tensor(value, cli, paths, tmp_path):
    from narrated.policy.checkpoint import PolicyCheckpointError, load_policy

    bad = tmp_path / "diverged"
    name = _diverged(Path(paths["policy"]), bad, value, record=False)
    with pytest.raises(PolicyCheckpointError, match=rf"tensor '{name}' has 1 of \d+ values NaN or infinite"):
        load_policy(bad)
    outcome = cli(["instruct", "put the duck in the red box", "--policy", str(bad), "--no-detector"])
    assert_one_line_error(outcome, "instruct", 2, f"tensor '{name}' has 1 of")


def test_a_damaged_trainer_state_is_refused_with_what_to_do(tmp_path):
    import torch

    from narrated.reward.checkpoint import CheckpointError
    from narrated.reward.train import load_trainer_state

    (tmp_path / "trainer.json").write_text("[]")
    optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(2))])
    with pytest.raises(CheckpointError, match="delete trainer.json to train from the start"):
        load_trainer_state(tmp_path, optimizer)


def test_a_failed_checkpoint_save_leaves_no_staging_folder(tmp_path, monkeypatch):
    import narrated.reward.checkpoint as checkpoint
    from narrated.reward.detector import RewardDetector

    detector = RewardDetector.load()

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(checkpoint, "write_json", full)
    with pytest.raises(OSError):
        checkpoint.save_checkpoint(tmp_path / "ck", detector.model, detector.vocab)
    assert list((tmp_path / "ck").iterdir()) == []


@pytest.mark.parametrize(("error", "message"), [
    (OSError(errno.EFBIG, os.strerror(errno.EFBIG), "ft/model.safetensors"), "the file is larger than this system"),
    (type("SafetensorError", (Exception,), {})("Error while serializing: I/O error: File too large (os error 27)"),
     "File too large while writing a checkpoint; the file is larger than this system allows"),
    (RuntimeError("[enforce fail at alloc_cpu.cpp:127] DefaultCPUAllocator: can't allocate memory: you tried"),
     "out of memory"),
], ids=["efbig", "safetensors-efbig", "torch-alloc"])
def test_machine_limits_are_described_in_one_line(error, message):
    from narrated.cli import describe

    code, line = describe(error)
    assert code == 1 and message in line and "\n" not in line


@pytest.mark.parametrize("command", ["ingest", "export"])
def test_overwrite_replaces_a_dataset_but_not_any_folder(command, cli, paths, tmp_path):
    mine = tmp_path / "work" / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    argv = {"ingest": ["ingest", paths["video"], "--transcript", paths["vtt"]],
            "export": ["export", "--data", paths["data"]]}[command]
    outcome = cli([*argv, "--out", str(mine), "--overwrite"])
    assert_one_line_error(outcome, command, 2, "--overwrite only replaces a dataset")
    assert (mine / "thesis.tex").read_text() == "precious" and outcome.changed == set()


@pytest.mark.parametrize(("argv", "command"), [
    (["generate", "--out", "loop/ds", "--videos", "1"], "generate"),
    (["train-policy", "--output", "gone", "--timesteps", "8"], "train-policy"),
], ids=["generate-loop", "train-policy-dangling"])
def test_an_output_through_a_broken_link_is_refused_before_work(argv, command, cli, tmp_path):
    os.symlink("loop", tmp_path / "work" / "loop")
    os.symlink(tmp_path / "nowhere", tmp_path / "work" / "gone")
    outcome = cli(argv)
    assert_one_line_error(outcome, command, 2, "is a symbolic link that leads nowhere")
    assert outcome.changed == set()


def test_a_video_through_a_looping_link_is_named_as_one(cli, paths, tmp_path):
    os.symlink("clip.mp4", tmp_path / "work" / "clip.mp4")
    outcome = cli(["ingest", "clip.mp4", "--transcript", paths["vtt"], "--out", "ing"])
    assert_one_line_error(outcome, "ingest", 2, "no such video file (a symbolic link that leads nowhere")


def test_record_writes_into_a_relative_out(cli, tmp_path):
    outcome = cli(["record", "--out", "rec", "--random", "--episodes", "1"])
    assert outcome.code == 0, outcome.err
    assert (tmp_path / "work" / "rec" / "narrated" / "namespace_metadata.json").is_file()
    assert_nothing_half_written(tmp_path)


def test_resume_uses_the_last_complete_checkpoint_and_drops_partial_ones(tmp_path):
    from narrated.policy.train import resume_folder

    assert resume_folder(tmp_path) is None
    (tmp_path / ".resume.partial-abc").mkdir()
    (tmp_path / ".resume.partial-abc" / "model.zip").write_bytes(b"half")
    old = tmp_path / ".resume.old"
    old.mkdir()
    (old / "model.zip").write_bytes(b"complete")
    assert resume_folder(tmp_path) == old  # a kill between the two renames of save_resume
    assert not (tmp_path / ".resume.partial-abc").exists()
    (tmp_path / "resume").mkdir()
    (tmp_path / "resume" / "model.zip").write_bytes(b"newer")
    assert resume_folder(tmp_path) == tmp_path / "resume"


def test_a_corrupt_resume_checkpoint_is_refused(tmp_path):
    from narrated.policy.checkpoint import PolicyCheckpointError
    from narrated.policy.train import load_resume

    (tmp_path / "model.zip").write_bytes(b"")
    with pytest.raises(PolicyCheckpointError, match="delete .* to train from the start"):
        load_resume(tmp_path, env=None, tensorboard_log=str(tmp_path / "tb"))


def test_generate_refuses_other_settings_on_an_existing_dataset(tmp_path):
    from narrated.demos.generate import Config, claim_folder
    from narrated.errors import PathError

    root = tmp_path / "ds"
    claim_folder(root, Config(out=root, image_size=64, fps=10.0))
    claim_folder(root, Config(out=root, image_size=64, fps=10.0, videos=30))  # more videos: a resume
    with pytest.raises(PathError, match=r"--image-size 64 -> 128, --fps 10.0 -> 5.0.*--overwrite"):
        claim_folder(root, Config(out=root, image_size=128, fps=5.0))
    (root / "videos").mkdir()
    claim_folder(root, Config(out=root, image_size=128, fps=5.0, overwrite=True))
    assert not (root / "videos").exists()
    assert json.loads((root / "meta" / "settings.json").read_text())["image_size"] == 128


def test_stage_cache_survives_copying_the_output_folder(tmp_path):
    from narrated.report.stages import Stage, run_pipeline

    calls = []

    def stages(out: Path):
        def data(ctx):
            calls.append("data")
            (Path(ctx.params["cache"]) / "d.txt").parent.mkdir(parents=True, exist_ok=True)
            (Path(ctx.params["cache"]) / "d.txt").write_text("data")
            return {"file": str(Path(ctx.params["cache"]) / "d.txt"), "own": str(ctx.folder / "x")}

        def use(ctx):
            calls.append("use")
            return {"read": Path(ctx.inputs["data"]["file"]).read_text()}

        shared = {"cache": str(out / "cache")}
        return [Stage("data", data, {"n": 1, **shared}, locations=("cache",)),
                Stage("use", use, dict(shared), depends=("data",), locations=("cache",))]

    first = tmp_path / "first"
    run_pipeline(stages(first), first / "stages", anchor=first)
    copy = tmp_path / "elsewhere" / "copy"
    shutil.copytree(first, copy)
    shutil.rmtree(first)
    results = run_pipeline(stages(copy), copy / "stages", anchor=copy)
    assert calls == ["data", "use"]
    assert all(r.cached for r in results.values())
    assert results["data"].results["file"] == str(copy / "cache" / "d.txt")
