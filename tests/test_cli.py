import re

import pytest

from narrated.cli import COMMANDS, _normalise_argv, main
from narrated.demos.format import NVDDataset


def test_generate_smoke(tmp_path, capsys):
    out = tmp_path / "nvd"
    main(["generate", "--out", str(out), "--videos", "1", "--min-demos", "2", "--max-demos", "2",
          "--image-size", "32"])
    assert len(NVDDataset(out)) == 1
    assert "end in the narrated relation" in capsys.readouterr().out


def _fields(config, prefix: str = ""):
    """(dotted name, flag name, positional) of every leaf field of a config dataclass, nested ones included."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(config, include_extras=True)
    for field in dataclasses.fields(config):
        kind, marks = hints[field.name], ()
        if typing.get_origin(kind) is typing.Annotated:
            kind, marks = kind.__origin__, kind.__metadata__
        name = field.name.replace("_", "-")
        if dataclasses.is_dataclass(kind):
            yield from _fields(kind, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", name, any("Positional" in repr(mark) for mark in marks)


def test_every_command_help_lists_its_own_options(capsys):
    import importlib

    for name, command in COMMANDS.items():
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        assert exit_info.value.code == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: narrated {name} "), text[:80]
        fields = list(_fields(importlib.import_module(command.config).Config))
        assert fields, name
        for dotted, flag, positional in fields:  # nested configs may drop their prefix (--epochs for train.epochs)
            shown = "positional arguments" in text if positional else any(
                re.search(rf"--{re.escape(option)}(?![\w.-])", text) for option in (dotted, flag))
            assert shown, f"narrated {name} --help does not list {dotted}"


def test_two_word_commands():
    assert _normalise_argv(["benchmark", "rewards", "--seeds", "1"]) == ["benchmark-rewards", "--seeds", "1"]
    assert _normalise_argv(["generate", "--out", "x"]) == ["generate", "--out", "x"]


def test_help_imports_no_heavy_module():
    """The parser is built from the config layer alone: torch and PyBullet load only when a command runs."""
    import subprocess
    import sys

    script = (
        "import sys\n"
        "from narrated.cli import COMMANDS, main\n"
        "for argv in (['--help'], *([name, '--help'] for name in COMMANDS)):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit as exit:\n"
        "        assert exit.code == 0, (argv, exit.code)\n"
        "print(sorted(m for m in ('torch', 'pybullet', 'stable_baselines3') if m in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.strip().splitlines()[-1] == "[]"


def test_each_command_module_re_exports_its_config():
    import importlib

    for name, command in COMMANDS.items():
        module = importlib.import_module(command.run.split(":")[0])
        assert module.Config is importlib.import_module(command.config).Config, name
        assert callable(command.function()), name


def test_shared_training_flags_stay_flat():
    from narrated.cli import _parse

    config, name = _parse(["finetune", "--epochs", "2", "--lr", "0.01", "--batch-size", "8", "--embed-dim", "8",
                           "--no-relative", "--init", "None"], "finetune")
    assert name == "finetune"
    assert (config.train.epochs, config.train.lr, config.train.batch_size) == (2, 0.01, 8)
    assert (config.model.embed_dim, config.model.relative) == (8, False)
    assert config.learning_rate() == 0.01
    default, _ = _parse(["finetune"], "finetune")
    assert default.train.epochs == 15 and default.learning_rate() == 5e-3  # from the pretrained --init
    pretrain, _ = _parse(["pretrain", "--margin", "0.5"], "pretrain")
    assert pretrain.train.epochs == 30 and pretrain.learning_rate() == 3e-3 and pretrain.train.margin == 0.5


def test_a_bad_choice_is_one_line_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["finetune", "--mined-scope", "everywhere"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == ("narrated finetune: error: --mined-scope must be one of pair, reference, any; got 'everywhere'; "
                   "see narrated finetune --help")
