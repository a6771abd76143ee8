"""The project's user-facing errors and the checks every command runs before it starts working.

Every error a user can fix derives from `NarratedError`; its message is one line that says what is
wrong and what to do. The CLI (`narrated.cli`) prints such an error as
``narrated COMMAND: error: MESSAGE`` and exits with `NarratedError.exit_code`; anything else is a bug
and keeps its traceback.

The checks below raise `ConfigError` (also a `ValueError`, so API callers that caught the old
`ValueError`s still do) and name the option as the command line spells it (``--image-size``).
This module imports nothing heavy: command configs call it from ``__post_init__``.
"""

from __future__ import annotations

import contextvars
import math
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


class NarratedError(Exception):
    """An error the user can fix; the message says what is wrong and what to do."""

    #: Exit status of the CLI for this error (2: bad usage or input, as argparse).
    exit_code = 2


class ConfigError(NarratedError, ValueError):
    """A command option or API argument is of the wrong type or out of range."""


class PathError(NarratedError, ValueError):
    """A name or path would leave its root folder, or a folder is not where output can go."""


_DEFERRED = contextvars.ContextVar("narrated_deferred_validation", default=False)


@contextmanager
def deferred_validation() -> Iterator[None]:
    """Within this block `validate_on_init` does nothing: the CLI validates after tyro has parsed
    (tyro would turn a `ValueError` from ``__post_init__`` into a multi-line box)."""
    token = _DEFERRED.set(True)
    try:
        yield
    finally:
        _DEFERRED.reset(token)


def validate_on_init(config) -> None:
    """Call ``config.validate()``, unless inside `deferred_validation`; for a config's ``__post_init__``."""
    if not _DEFERRED.get():
        config.validate()


def flag(name: str) -> str:
    """The command-line spelling of a config field: ``image_size`` -> ``--image-size``."""
    return "--" + name.replace("_", "-")


def _number(name: str, value: Any, integer: bool) -> float:
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{flag(name)} must be {kind}, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{flag(name)} must be a finite number, got {value!r}")
    return value


def at_least(name: str, value: Any, low: float, integer: bool = True, why: str = "") -> None:
    """Raise `ConfigError` unless ``value >= low``."""
    _number(name, value, integer)
    if value < low:
        raise ConfigError(f"{flag(name)} must be at least {low:g}, got {value!r}{'; ' + why if why else ''}")


def positive(name: str, value: Any, why: str = "") -> None:
    """Raise `ConfigError` unless `value` is a finite number > 0."""
    _number(name, value, integer=False)
    if not value > 0:
        raise ConfigError(f"{flag(name)} must be greater than 0, got {value!r}{'; ' + why if why else ''}")


def between(name: str, value: Any, low: float, high: float, integer: bool = True, low_open: bool = False,
            why: str = "") -> None:
    """Raise `ConfigError` unless `value` lies in ``[low, high]`` (``(low, high]`` with `low_open`)."""
    _number(name, value, integer)
    ok = (low < value if low_open else low <= value) and value <= high
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ConfigError(f"{flag(name)} must be in {interval}, got {value!r}{'; ' + why if why else ''}")


def one_of(name: str, value: Any, choices: tuple) -> None:
    """Raise `ConfigError` unless `value` is one of `choices`."""
    if value not in choices:
        raise ConfigError(f"{flag(name)} must be one of {', '.join(map(str, choices))}; got {value!r}")


def non_empty(name: str, values: tuple | list, choices: tuple | None = None) -> None:
    """Raise `ConfigError` if `values` is empty or (with `choices`) holds an unknown value."""
    if len(values) == 0:
        raise ConfigError(f"{flag(name)} is empty: give at least one value"
                          + (f" ({', '.join(map(str, choices))})" if choices else ""))
    if choices is not None:
        unknown = [v for v in values if v not in choices]
        if unknown:
            raise ConfigError(f"{flag(name)} has unknown value(s) {', '.join(map(str, unknown))}; "
                              f"choose from {', '.join(map(str, choices))}")


#: A plain name: letters, digits, ``_ . -``, not starting with ``.`` or ``-``; never a path.
_PLAIN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")


def plain_name(value: str, what: str) -> str:
    """Return `value` if it is a plain file name (no folder, no ``..``); raise `PathError` otherwise.

    Args:
        value: the id or name, e.g. a video id or a run name.
        what: how to call it in the message, e.g. ``"--video-id"`` or ``"video id in episodes.jsonl"``.
    """
    if not isinstance(value, str) or not _PLAIN.match(value) or ".." in value:
        raise PathError(f"{what} {value!r} is not a plain name; use letters, digits, '_', '.' and '-' only "
                        "(no '/' or '..'), starting with a letter, digit or '_'")
    return value


def inside(root: str | os.PathLike, path: str | os.PathLike, what: str) -> Path:
    """`path` resolved (symlinks followed); raise `PathError` if it lies outside `root`."""
    root_resolved, resolved = Path(root).resolve(), Path(path).resolve()
    if resolved != root_resolved and root_resolved not in resolved.parents:
        raise PathError(f"{what} {path} leads outside {root} (to {resolved}); datasets must not link outside "
                        "themselves: replace the link with the file")
    return resolved


def output_folder(name: str, path: str | os.PathLike) -> None:
    """Raise `PathError` if `path` cannot be an output folder: a file, or below a file or a read-only folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise PathError(f"{flag(name)} {path} is a file, not a folder; choose another {flag(name)}")
    existing = path
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise PathError(f"{flag(name)} {path} lies below {existing}, which is a file; choose another {flag(name)}")
    if existing.exists() and not os.access(existing, os.W_OK | os.X_OK):
        raise PathError(f"{flag(name)} {path}: {existing} is not writable; choose a folder you can write to")


def input_path(name: str, path: str | os.PathLike, kind: str = "any", hint: str = "") -> None:
    """Raise `PathError` unless `path` exists (as a file with ``kind="file"``, a folder with ``"dir"``)."""
    path = Path(path)
    tail = f"; {hint}" if hint else ""
    if not path.exists():
        raise PathError(f"{flag(name)} {path}: no such {'folder' if kind == 'dir' else 'file'}{tail}")
    if kind == "dir" and not path.is_dir():
        raise PathError(f"{flag(name)} {path} is a file, not a folder{tail}")
    if kind == "file" and not path.is_file():
        raise PathError(f"{flag(name)} {path} is a folder, not a file{tail}")
