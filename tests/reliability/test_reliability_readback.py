"""Faults of the third round (issue 24 items 3, 10, 11, 15): a background writer thread on a full disk, a resume
into a run trained with other settings, the Python API's argument checks, and what is read back from disk
(stage records, cache entries, checkpoint configs) checked before use."""

from __future__ import annotations

import errno
import json
import math
import os
import re
import subprocess
import sys
import threading
from dataclasses import dataclass

import numpy as np
import pytest
from reliability_harness import assert_one_line_error


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_under_tensorboard_is_the_disk_full_line_without_a_thread_traceback(cli, paths, monkeypatch):
    from tensorboard.summary.writer.record_writer import RecordWriter

    monkeypatch.setattr(RecordWriter, "write", _full_disk)  # the writer thread's first event write fails
    monkeypatch.setattr(threading, "excepthook", threading.__excepthook__)  # Python's printing hook, not pytest's
    outcome = cli(["finetune", "--data", paths["data"], "--init", "None", "--out", "ft", "--epochs", "3",
                   "--runs", "tb", "--no-progress"])
    assert_one_line_error(outcome, "finetune", 1, "No space left on device; the disk is full")
    assert "Exception in thread" not in outcome.err



def test_a_failed_training_stops_its_tensorboard_writer_thread(cli, paths, monkeypatch):
    import narrated.reward.pretrain as pretrain

    def writers() -> set[threading.Thread]:
        return {t for t in threading.enumerate() if type(t).__name__ == "_AsyncWriterThread" and t.is_alive()}

    monkeypatch.setattr(pretrain, "save_checkpoint", _full_disk)  # the first epoch's checkpoint meets a full disk
    before = writers()  # other tests' runs in this process may have left theirs
    outcome = cli(["finetune", "--data", paths["data"], "--init", "None", "--out", "ft", "--epochs", "3",
                   "--runs", "tb", "--no-progress"])
    assert_one_line_error(outcome, "finetune", 1, "No space left on device; the disk is full")
    assert not writers() - before  # closed on the way out, not left running beside the next command

def _help(columns: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": columns}
    return subprocess.run([sys.executable, "-m", "narrated.cli", "generate", "--help"], env=env, capture_output=True,
                          text=True, timeout=120)


def test_help_at_a_few_columns_is_formatted_as_at_the_narrowest_readable_width():
    from narrated.cli import MIN_HELP_WIDTH

    narrow, readable = _help("5"), _help(str(MIN_HELP_WIDTH))  # tyro's wrapping at 5 columns never ended
    assert narrow.returncode == 0, narrow.stderr
    assert narrow.stdout == readable.stdout
    assert "--image-size" in narrow.stdout


def test_the_width_guard_gives_columns_back(monkeypatch, capsys):
    from narrated.cli import main

    monkeypatch.setenv("COLUMNS", "5")
    with pytest.raises(SystemExit) as stopped:
        main(["export", "--help"])
    assert stopped.value.code == 0 and "--out" in capsys.readouterr().out
    assert os.environ["COLUMNS"] == "5"  # an in-process caller's environment is left as it was


# ------------------------------------------------------------------ the Python API checks like the CLI (item 11)

class _NotAProvider:
    shaping_scale = 1.0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"reward": 5}, "reward must be one of 'oracle', 'learned', 'learned-dense' or a RewardProvider"),
    ({"reward": _NotAProvider()}, "or a RewardProvider (with goal() and success()"),
    ({"reward": "learnt"}, "reward must be one of oracle, learned, learned-dense; got 'learnt'"),
    ({"shaping_scale": math.nan}, "shaping_scale must be a finite number, got nan"),
    ({"shaping_scale": -2.0}, "shaping_scale must be at least 0"),
    ({"progress_scale": math.inf}, "progress_scale must be a finite number"),
    ({"shaped": "false"}, "shaped must be True or False, got 'false'"),
    ({"shaped": 0}, "shaped must be True or False, got 0"),
    ({"synthesis_samples": 10**9}, "synthesis_samples must be at most 100000, got 1000000000"),
    ({"synthesis_samples": 2.5}, "synthesis_samples must be an integer"),
    ({"obs_mode": "lidar"}, "obs_mode must be one of object, rgb; got 'lidar'"),
    ({"split": "test"}, "split must be one of seen, unseen"),
    ({"render_mode": "human"}, "render_mode must be None or 'rgb_array'"),
    ({"box_source": "lidar"}, "box_source must be one of projected, render"),
], ids=lambda value: value if isinstance(value, str) and len(value) < 20 else None)
def test_env_arguments_are_checked_by_the_cli_rules_naming_the_argument(kwargs, message):
    from narrated.errors import NarratedError
    from narrated.policy.envs.place import PlaceObjectEnv

    with pytest.raises(ValueError, match=re.escape(message)) as raised:
        PlaceObjectEnv(**kwargs)
    assert isinstance(raised.value, NarratedError) and "\n" not in str(raised.value)


def test_the_env_and_the_cli_refuse_a_value_by_one_rule(cli):
    from narrated.policy.envs.place import PlaceObjectEnv

    with pytest.raises(ValueError) as raised:
        PlaceObjectEnv(synthesis_samples=10**9)
    outcome = cli(["train-policy", "--synthesis-samples", str(10**9), "--output", "pol"])
    as_flag = str(raised.value).replace("synthesis_samples", "--synthesis-samples")
    assert_one_line_error(outcome, "train-policy", 2, as_flag)


def test_a_closed_env_says_so():
    from gymnasium.error import ClosedEnvironmentError

    from narrated.policy.envs.place import PlaceObjectEnv

    env = PlaceObjectEnv()
    env.reset(seed=0)
    env.close()
    env.close()  # twice is fine, as gymnasium's envs
    for call in (lambda: env.step(0), lambda: env.reset(seed=1)):
        with pytest.raises(ClosedEnvironmentError, match=r"on a closed env: .*make a new env"):
            call()


def test_synthesis_samples_beyond_the_bound_are_refused_before_drawing():
    from narrated.policy.synthesis import GoalSynthesizer

    with pytest.raises(ValueError, match="samples must be at most 100000, got 1000000000"):
        GoalSynthesizer(scorer=None, samples=10**9)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"n_frames": 10**12, "fps": 10.0}, "n_frames must be at most 10000000, got 1000000000000"),
    ({"n_frames": -1, "fps": 10.0}, "n_frames must be at least 0"),
    ({"n_frames": 10, "fps": 0.0}, "fps must be greater than 0"),
    ({"n_frames": 10, "fps": 10.0, "k": 0}, "k must be at least 1"),
    ({"n_frames": 10, "fps": math.nan}, "fps must be a finite number"),
])
def test_segment_refuses_sizes_before_allocating(kwargs, message):
    from narrated.demos.segment import segment

    with pytest.raises(ValueError, match=re.escape(message)):
        segment([], **kwargs)
    assert segment([], n_frames=np.int64(4), fps=np.float32(2.0)) == []  # numpy scalars are numbers too


def test_an_unknown_video_id_is_named_as_unknown(tiny_dataset):
    from narrated.demos.dataset import NVDDataset
    from narrated.demos.format import DatasetError

    data = NVDDataset(tiny_dataset)
    for call in (data.read_frames, data.narration, data.video_path, data.episode):
        with pytest.raises(DatasetError, match=rf"no video 'nope' in .*; it has {data.video_ids[0]}"):
            call("nope")


# ------------------------------------------------------------------ resume refuses changed settings (item 10)

def _tiny_run(tmp_path, **overrides):
    from narrated.config.train_policy import Config

    settings = {"timesteps": 20, "learning_starts": 10, "batch_size": 8, "checkpoint_every": 10, "name": "r",
                "output": tmp_path / "pol", "runs_dir": tmp_path / "runs", "progress": False} | overrides
    return Config(**settings)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished tiny train-policy run (its resume checkpoint kept), copied by each test that changes it."""
    from narrated.policy.train import train

    root = tmp_path_factory.mktemp("finished")
    train(_tiny_run(root))
    return root / "pol"


@pytest.mark.parametrize(("flags", "named"), [
    (("--reward", "learned"), "--reward oracle, not learned"),
    (("--obs", "rgb", "--batch-size", "8"), "--obs object, not rgb"),
    (("--gamma", "0.5", "--learning-rate", "0.01"), "--learning-rate 0.001, not 0.01 (and --gamma)"),
    (("--no-shaped",), "--shaped True, not False"),
    (("--seed", "3", "--name", "r"), "--seed 0, not 3"),
])
def test_a_resume_with_other_trained_settings_is_refused_before_work(flags, named, finished_run, tmp_path, cli):
    import shutil

    shutil.copytree(finished_run, tmp_path / "pol")
    base = ["train-policy", "--output", str(tmp_path / "pol"), "--name", "r", "--runs-dir", str(tmp_path / "runs"),
            "--timesteps", "20", "--learning-starts", "10", "--checkpoint-every", "10", "--batch-size", "8"]
    outcome = cli([*base, *flags])
    assert_one_line_error(outcome, "train-policy", 2, f"pol/r was trained with {named}")
    assert "would mix two trainings" in outcome.lines[0]
    assert not outcome.changed  # refused before any env, network or log


def test_a_resume_with_more_timesteps_continues(finished_run, tmp_path):
    import shutil

    from narrated.policy.train import load_resume, resume_folder, train

    shutil.copytree(finished_run, tmp_path / "pol")
    train(_tiny_run(tmp_path, timesteps=30, eval_every=0, progress=False))
    model = load_resume(resume_folder(tmp_path / "pol" / "r"), env=None, tensorboard_log=str(tmp_path / "tb"))
    assert model.num_timesteps == 30


def test_a_finished_policy_without_a_resume_checkpoint_is_not_replaced_by_other_settings(tmp_path):
    from narrated.errors import ConfigError
    from narrated.policy.train import train

    train(_tiny_run(tmp_path, checkpoint_every=0))
    (tmp_path / "pol" / "r" / "run.json").unlink()  # as a run of an older narrated left it: config.json only
    with pytest.raises(ConfigError, match=r"trained with --reward oracle, not learned \(config.json\); replacing "):
        train(_tiny_run(tmp_path, checkpoint_every=0, reward="learned"))
    train(_tiny_run(tmp_path, checkpoint_every=0, timesteps=25))  # the same settings: trained again, as before


# ------------------------------------------------------------------ records and caches read back (item 15)

@dataclass(frozen=True)
class _Made:
    path: str
    count: int


def _stages(calls: list[str]):
    from narrated.report.stages import Stage

    def make(ctx):
        calls.append("made")
        (ctx.folder / "made.txt").write_text("made\n")
        return _Made(str(ctx.folder / "made.txt"), 1)

    def after(ctx):
        calls.append("after")
        return {"count": ctx.inputs["made"].count + 1}

    return [Stage("made", make, {"n": 1}, result_type=_Made), Stage("after", after, {}, depends=("made",))]


def _truncate(path):
    path.write_text(path.read_text()[:25])


def _as_list(path):
    path.write_text("[1, 2]")


def _without_results(path):
    path.write_text(json.dumps({k: v for k, v in json.loads(path.read_text()).items() if k != "results"}))


def _wall(value):
    def damage(path):
        path.write_text(json.dumps(json.loads(path.read_text()) | {"wall_s": value}))
    return damage


def _other_results(path):
    path.write_text(json.dumps(json.loads(path.read_text()) | {"results": {"path": "x", "colour": 2}}))


def _file_gone(path):
    (path.parent / "made.txt").unlink()


def _binary(path):
    path.write_bytes(b"\xff\xfe\x00garbage")


def _files_not_a_list(path):
    path.write_text(json.dumps(json.loads(path.read_text()) | {"files": "made.txt"}))


@pytest.mark.parametrize(("damage", "said"), [
    (_truncate, "cannot be read (JSONDecodeError"),
    (_as_list, "it holds a JSON list, not an object"),
    (_without_results, "it has no results"),
    (_wall("NaN"), "its key or wall time is not what a finished stage writes"),
    (_wall(-1), "its key or wall time is not what a finished stage writes"),
    (_other_results, "its results are not those of the stage"),
    (_file_gone, "it names $OUT/made/made.txt, which is gone"),
    (_binary, "cannot be read (UnicodeDecodeError"),
    (_files_not_a_list, "its files are not a list of paths"),
], ids=["truncated", "list", "no-results", "nan-wall", "negative-wall", "other-results", "file-gone", "binary",
        "files-garbage"])
def test_a_damaged_stage_record_is_rebuilt_with_a_note(damage, said, tmp_path, capsys):
    from narrated.report.stages import run_pipeline

    calls: list[str] = []
    first = run_pipeline(_stages(calls), tmp_path, anchor=tmp_path)
    record = tmp_path / "made" / "stage.json"
    damage(record)
    capsys.readouterr()
    again = run_pipeline(_stages(calls), tmp_path, anchor=tmp_path)
    out = capsys.readouterr().out
    assert calls == ["made", "after", "made"]  # never taken as finished (the next stage's key did not change)
    assert f"note: {record} is damaged: {said}" in out and "running stage made again" in out
    assert again["made"].results == first["made"].results and not again["made"].cached
    assert run_pipeline(_stages(calls), tmp_path, anchor=tmp_path)["made"].cached  # the rebuilt record holds
    assert calls == ["made", "after", "made"]


def test_a_stage_record_of_other_settings_is_out_of_date_without_a_note(tmp_path, capsys):
    from narrated.report.stages import run_pipeline

    calls: list[str] = []
    run_pipeline(_stages(calls), tmp_path)
    record = tmp_path / "made" / "stage.json"
    record.write_text(json.dumps(json.loads(record.read_text()) | {"key": "0123456789abcdef"}))
    capsys.readouterr()
    run_pipeline(_stages(calls), tmp_path)
    assert calls == ["made", "after", "made"] and "note:" not in capsys.readouterr().out


def _examples(count: int = 3):
    from narrated.reward.scenes import BoxExamples

    rows = [(f"the duck is in box {i}", (1, 2, 3 + i, 4), (0, 0, 8, 8), "in", 1.0, "in", f"p{i}") for i in range(count)]
    return BoxExamples.from_rows(rows, (16, 16))


def _cut_zip(path):
    path.write_bytes(path.read_bytes()[:40])


def _not_a_zip(path):
    path.write_text("this is not an npz\n")


def _an_array_short(path):  # a valid npz without the labels array
    with np.load(path) as data:
        kept = {k: data[k] for k in data.files if k != "labels"}
    with open(path, "wb") as handle:
        np.savez(handle, **kept)


@pytest.mark.parametrize("damage", [_cut_zip, _not_a_zip, _an_array_short], ids=["cut", "garbage", "array-missing"])
def test_a_damaged_cached_image_set_is_built_again_with_a_note(damage, tmp_path, capsys):
    from narrated.reward.benchmark import cached_examples

    path, builds = tmp_path / "static_3.npz", []

    def build():
        builds.append(1)
        return _examples()

    cached_examples(path, build)
    damage(path)
    again = cached_examples(path, build)
    assert len(builds) == 2 and again.labels.tolist() == _examples().labels.tolist()
    assert f"note: the cache entry {path} is damaged (" in capsys.readouterr().out
    assert cached_examples(path, build).sentences == again.sentences and len(builds) == 2  # the new one is read


def test_a_cache_entry_with_its_companion_file_gone_is_built_again(tmp_path, capsys):
    from narrated.caches import read_cached

    def load(path):
        return path.read_text() + (path.with_suffix(".extra")).read_text()

    def save(path, value):
        path.write_text(value[:1])
        path.with_suffix(".extra").write_text(value[1:])

    path = tmp_path / "entry.txt"
    assert read_cached(path, load, lambda: "ab", save) == "ab"
    path.with_suffix(".extra").unlink()
    assert read_cached(path, load, lambda: "ab", save) == "ab"
    assert "is damaged (FileNotFoundError" in capsys.readouterr().out


def test_a_cache_entry_that_cannot_be_read_for_the_machine_is_not_damage(tmp_path):
    from narrated.caches import read_cached

    def load(path):
        raise PermissionError(13, "Permission denied", str(path))

    (tmp_path / "entry").write_text("x")
    with pytest.raises(PermissionError):  # the CLI's one line for it; never rebuilt over a file it cannot read
        read_cached(tmp_path / "entry", load, lambda: "y", lambda path, value: None)


@pytest.mark.parametrize("where", ["benchmark", "figures"])
def test_a_cached_dataset_is_checked_by_generate_each_time_it_is_used(where, tmp_path, monkeypatch, capsys):
    import narrated.demos.generate as generate_module
    import narrated.reward.benchmark as benchmark
    from narrated.reward.figures import test_video

    made = []

    def generate(config, progress=True):
        made.append(config.out)
        return {"redone": ["videos/video_0000000.mp4: the encoded video cannot be decoded"] if len(made) > 1 else []}

    monkeypatch.setattr(benchmark, "generate_dataset", generate)
    monkeypatch.setattr(generate_module, "generate_dataset", generate)
    for _ in range(2):  # the second call finds the folder there, with a frames.parquet
        out = benchmark.demonstration_dataset(tmp_path, 1, 0, False) if where == "benchmark" else test_video(tmp_path)
        (out / "frames.parquet").parent.mkdir(parents=True, exist_ok=True)
        (out / "frames.parquet").write_bytes(b"")
    assert len(made) == 2
    said = capsys.readouterr().out
    assert f"note: the cached dataset {out} had 1 damaged video(s), made again (first: videos/" in said


def _edited_copy(source, target, edit):
    import shutil

    shutil.copytree(source, target)
    record = json.loads((target / "config.json").read_text())
    edit(record)
    (target / "config.json").write_text(json.dumps(record))  # config.json has no SHA-256 of its own
    return target


@pytest.mark.parametrize(("field", "value"), [("hidden", 10**9), ("embed_dim", -3), ("scorer_hidden", "64"),
                                              ("threshold_hidden", 0), ("progress_hidden", 2.5)])
def test_reward_checkpoint_sizes_are_checked_before_torch_builds_the_model(field, value, tmp_path, cli, paths):
    from narrated.reward.checkpoint import CheckpointError, load_checkpoint
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    bad = _edited_copy(DEFAULT_CHECKPOINT, tmp_path / "edited", lambda record: record["model"].update({field: value}))
    with pytest.raises(CheckpointError, match=rf"config.json: {field} is {re.escape(repr(value))}, not an integer in"):
        load_checkpoint(bad)
    outcome = cli(["finetune", "--data", paths["data"], "--init", str(bad), "--out", "ft", "--epochs", "1"])
    assert_one_line_error(outcome, "finetune", 2, f"{field} is {value!r}, not an integer in")


@pytest.mark.parametrize("value", [10**9, -1, "six", None])
def test_policy_checkpoint_goal_width_is_checked_before_torch_builds_the_network(value, tmp_path):
    from narrated.policy.checkpoint import PolicyCheckpointError, load_policy
    from narrated.policy.instruct import DEFAULT_POLICY

    bad = _edited_copy(DEFAULT_POLICY, tmp_path / "edited", lambda record: record.update(
        {"task": "relations", "goal_features": value, "format_version": max(5, record["format_version"])}))
    with pytest.raises(PolicyCheckpointError, match=rf"goal_features is {re.escape(repr(value))}, not an integer"):
        load_policy(bad)


def test_the_shipped_checkpoints_have_sane_sizes():
    from narrated.policy.checkpoint import load_policy
    from narrated.policy.instruct import DEFAULT_POLICY
    from narrated.reward.checkpoint import load_checkpoint
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    load_checkpoint(DEFAULT_CHECKPOINT)
    load_policy(DEFAULT_POLICY)


@pytest.mark.parametrize("damage", [b'{"reward": "ora', b"[1, 2]", b"\xff\xfe"], ids=["cut", "list", "binary"])
def test_a_resume_whose_run_record_is_damaged_is_refused(damage, finished_run, tmp_path):
    import shutil

    from narrated.errors import ConfigError
    from narrated.policy.train import train

    shutil.copytree(finished_run, tmp_path / "pol")
    (tmp_path / "pol" / "r" / "run.json").write_bytes(damage)
    with pytest.raises(ConfigError, match=r"run.json is damaged, so the settings that made .* are unknown; delete"):
        train(_tiny_run(tmp_path, timesteps=30))
