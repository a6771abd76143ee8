"""train-policy's progress off a terminal: plain lines over action selections instead of SB3's bar."""

from __future__ import annotations

from narrated.policy.train import Config, train
from narrated.progressbar import PREFIX


def test_training_prints_plain_lines_when_stdout_is_not_a_terminal(tmp_path, capsys):
    config = Config(timesteps=40, learning_starts=10, batch_size=8, buffer_size=100, output=tmp_path / "out",
                    runs_dir=tmp_path / "runs", progress=True, checkpoint_every=0, eval_every=0)
    train(config)
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith(PREFIX)]
    assert lines[0] == f"{PREFIX} action selections: 0/40 (0%), started"
    assert lines[-1].startswith(f"{PREFIX} action selections: 40/40 (100%), done in ")
