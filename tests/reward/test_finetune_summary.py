"""`narrated finetune`'s summary line names what was skipped in words, and nothing when nothing was."""

from __future__ import annotations

from narrated.cli import main
from narrated.reward.pairs import demonstration_examples


def test_the_summary_says_what_was_skipped_in_words(tmp_path, nvd_dataset, capsys):
    main(["finetune", "--data", str(nvd_dataset), "--init", "None", "--out", str(tmp_path / "ft"), "--epochs", "1",
          "--runs", "None", "--no-progress"])
    line = " ".join(capsys.readouterr().out.split())
    skipped = demonstration_examples(nvd_dataset, 3, videos=14).skipped
    assert "{" not in line and "}" not in line
    if skipped:
        assert "; skipped " + ", ".join(f"{n} {reason}" for reason, n in skipped.items()) + ")" in line
    else:
        assert "skipped" not in line
