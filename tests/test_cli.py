import pytest

from narrated.cli import COMMANDS, _normalise_argv, main
from narrated.demos.format import NVDDataset


def test_generate_smoke(tmp_path, capsys):
    out = tmp_path / "nvd"
    main(["generate", "--out", str(out), "--videos", "1", "--min-demos", "2", "--max-demos", "2",
          "--image-size", "32"])
    assert len(NVDDataset(out)) == 1
    assert "end in the narrated relation" in capsys.readouterr().out


def test_every_command_has_help(capsys):
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        assert exit_info.value.code == 0
        assert "--" in capsys.readouterr().out


def test_two_word_commands():
    assert _normalise_argv(["benchmark", "rewards", "--seeds", "1"]) == ["benchmark-rewards", "--seeds", "1"]
    assert _normalise_argv(["generate", "--out", "x"]) == ["generate", "--out", "x"]
