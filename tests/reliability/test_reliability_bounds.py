"""Every count and duration a typo can inflate has an upper bound, shown in ``--help`` beside its default and
refused past it in one line (issue 24 item 12). The bounds are `narrated.errors.COUNT_LIMITS`; the help reads them
from there (`narrated.cli.show_bounds`), so this test walks every command's fields, nested configs included."""

from __future__ import annotations

import dataclasses
import importlib
import re
import typing

import pytest
from reliability_harness import assert_one_line_error

from narrated.cli import COMMANDS, main
from narrated.errors import COUNT_LIMITS, flag


def _bounded_fields(cls: type) -> list[str]:
    names = []
    hints = typing.get_type_hints(cls, include_extras=True)
    for field in dataclasses.fields(cls):
        hint = hints[field.name]
        inner = typing.get_args(hint)[0] if typing.get_origin(hint) is typing.Annotated else hint
        if dataclasses.is_dataclass(inner):
            names += _bounded_fields(inner)
        elif field.name in COUNT_LIMITS:
            names.append(field.name)
    return names


BOUNDED = {name: _bounded_fields(importlib.import_module(entry.config).Config) for name, entry in COMMANDS.items()}


def _help(command: str, capsys, monkeypatch) -> dict[str, str]:
    """Each option's help text in ``COMMAND --help``, by its flag (continuation lines joined)."""
    monkeypatch.setenv("COLUMNS", "400")
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    lines = [raw.replace("│", " ").rstrip() for raw in capsys.readouterr().out.splitlines()]
    indents = [len(line) - len(line.lstrip()) for line in lines]
    margin = min(i for line, i in zip(lines, indents, strict=True) if re.match(r"\s*--[a-z]", line))
    options, current = {}, None
    for line, indent in zip(lines, indents, strict=True):
        text = line.strip()
        if re.match(r"--[a-z]", text) and indent == margin:  # a flag, not help text that names one
            current = text.split()[0]
            options[current] = text
        elif current is not None and text and not set(text) <= set("─╭╮╰╯- "):
            options[current] += " " + text
    return options


def test_some_command_fields_are_bounded():
    assert sum(map(len, BOUNDED.values())) >= 60  # e.g. finetune: --videos, --epochs, --batch-size, --k, ...
    assert {"epochs", "eval_episodes", "videos", "timesteps", "fps", "synthesis_samples"} <= \
        {name for names in BOUNDED.values() for name in names}


@pytest.mark.parametrize("command", [c for c in COMMANDS if BOUNDED[c]])
def test_help_shows_every_bound_beside_its_default(command, capsys, monkeypatch):
    options = _help(command, capsys, monkeypatch)
    for name in BOUNDED[command]:
        text = " ".join(options[flag(name)].split())
        assert re.search(rf"\(default: [^)]*; at most {COUNT_LIMITS[name].most}\)", text), (command, name, text)


# New bounds: a frame rate, seed counts, keyframe interval and threads (fresh values, not the examples).
PAST = [
    ("generate", ("--out", "ds", "--fps", "5000"), "--fps must be at most 1000, got 5000.0"),
    ("benchmark-rewards", ("--out", "b", "--seeds", "250"), "--seeds must be at most 100, got 250"),
    ("benchmark-rewards", ("--out", "b", "--sweep-seeds", "101"), "--sweep-seeds must be at most 100"),
    ("export", ("--data", ".", "--out", "lr", "--keyframe-interval", "1000000"), "--keyframe-interval must be at most"),
    ("train-policy", ("--torch-threads", "100000"), "--torch-threads must be at most 1024"),
    ("ingest", ("clip.mp4", "--out", "i", "--transcript", "t.vtt", "--detect-stride", "10000000"),
     "--detect-stride must be at most 100000"),
    ("benchmark-policies", ("--output", "p", "--test-episodes", "2000000"), "--test-episodes must be at most 100000"),
]


@pytest.mark.parametrize("command,argv,message", PAST, ids=[f"{c}{a[-2]}" for c, a, _ in PAST])
def test_a_value_past_its_bound_is_one_line_and_changes_nothing(command, argv, message, cli):
    outcome = cli([command, *argv])
    assert_one_line_error(outcome, command, 2, message)
    assert not outcome.changed


def test_the_bound_itself_is_accepted_by_the_check():
    from narrated.config.generate import Config
    from narrated.errors import check_fields

    check_fields(Config(out="ds", fps=1000))
