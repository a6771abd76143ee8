"""Faults of the third round (issue 24 items 3, 10, 11, 15): a background writer thread on a full disk, a resume
into a run trained with other settings, the Python API's argument checks, and what is read back from disk
(stage records, cache entries, checkpoint configs) checked before use."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import threading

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
