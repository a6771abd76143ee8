"""The reliability suite's harness: run the CLI in-process and check what a user would see.

`cli` runs ``narrated.cli.main`` in a sandbox folder (the working directory) and returns an `Outcome`:
exit code, stdout, stderr, and every path under the test's folder that the run created or changed.
A case then asserts the exact behaviour: exit code, exactly one stderr line of the form
``narrated COMMAND: error: ...``, nothing written (outside its folder, or at all), no temp files left.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from reliability_harness import Outcome, snapshot

from narrated.cli import main


@pytest.fixture
def cli(tmp_path, monkeypatch, capsys):
    """Run the CLI in-process in ``tmp_path/work``; returns a function argv -> `Outcome`."""
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    monkeypatch.chdir(work)
    monkeypatch.delenv("NARRATED_DEBUG", raising=False)

    def run(argv: list[str]) -> Outcome:
        before = snapshot(tmp_path)
        capsys.readouterr()
        try:
            main(list(argv))
            code = 0
        except SystemExit as error:
            code = error.code if isinstance(error.code, int) else 1
        out, err = capsys.readouterr()
        after = snapshot(tmp_path)
        changed = {p for p, v in after.items() if before.get(p) != v}
        return Outcome(code, out, err, changed)

    return run


@pytest.fixture(scope="session")
def tiny_dataset(tiny_dataset_factory):
    """One simulated video with two demonstrations, 32 px (built once per session)."""
    return tiny_dataset_factory(videos=1, demos=2, image_size=32)


@pytest.fixture
def paths(tmp_path, tiny_dataset) -> dict[str, str]:
    """The names the cases' command lines use: a dataset copy, a plain file, the shipped reward checkpoint..."""
    from narrated.policy.instruct import DEFAULT_POLICY
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    copy = tmp_path / "copy"
    shutil.copytree(tiny_dataset, copy)
    a_file = tmp_path / "work" / "a_file.txt"
    a_file.parent.mkdir(exist_ok=True)
    a_file.write_text("not a folder\n")
    video = next((copy / "videos").iterdir())
    transcript = tmp_path / "work" / "talk.vtt"
    transcript.write_text("WEBVTT\n\n1\n00:00:00.000 --> 00:00:01.000\nput the duck in the box\n")
    return {"copy": str(copy), "data": str(tiny_dataset), "file": str(a_file), "reward": str(DEFAULT_CHECKPOINT),
            "video": str(video), "vtt": str(transcript), "missing": str(tmp_path / "work" / "missing"),
            "vid": video.stem, "policy": str(DEFAULT_POLICY)}


@pytest.fixture
def clip(tmp_path, tiny_dataset) -> dict[str, str]:
    """What the input and store cases need, without the checkpoints `paths` imports: the dataset, one of its
    videos (and its id), a one-cue WebVTT transcript in the working folder."""
    video = next((Path(tiny_dataset) / "videos").iterdir())
    transcript = tmp_path / "work" / "talk.vtt"
    transcript.parent.mkdir(exist_ok=True)
    transcript.write_text("WEBVTT\n\n1\n00:00:00.000 --> 00:00:01.000\nput the duck in the box\n")
    return {"data": str(tiny_dataset), "video": str(video), "vid": video.stem, "vtt": str(transcript)}
