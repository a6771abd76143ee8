"""Faults of the third round (issue 24 items 3, 10, 11, 15): a background writer thread on a full disk, a resume
into a run trained with other settings, the Python API's argument checks, and what is read back from disk
(stage records, cache entries, checkpoint configs) checked before use."""

from __future__ import annotations

import errno
import math
import os
import re
import subprocess
import sys
import threading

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
