"""Helpers of the reliability suite (imported by its conftest and tests): outcomes, cases, assertions."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Outcome:
    code: int
    out: str
    err: str
    changed: set[str] = field(default_factory=set)

    @property
    def lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]


@dataclass(frozen=True)
class Case:
    """One bad input: the command line (``{name}`` fields filled from the `paths` fixture), the exit code and
    a fragment of the one error line; `setup` corrupts the fixture copy in ``paths["copy"]`` first."""

    id: str
    argv: tuple[str, ...]
    code: int
    message: str
    setup: object = None


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file and folder under `root`, by relative path (links not followed)."""
    entries = {}
    for path in root.rglob("*"):
        stat = path.lstat()
        entries[str(path.relative_to(root))] = (0 if path.is_dir() else stat.st_size, stat.st_mtime_ns)
    return entries


def assert_one_line_error(outcome: Outcome, command: str | None, code: int, message: str) -> None:
    """The exact user-facing behaviour of a refused command."""
    prefix = f"narrated {command}: error: " if command else "narrated: error: "
    assert outcome.code == code, (outcome.code, outcome.err)
    assert len(outcome.lines) == 1, outcome.err
    line = outcome.lines[0]
    assert line.startswith(prefix), line
    assert message in line, line
    assert "Traceback" not in outcome.err


def assert_nothing_half_written(root: Path) -> None:
    """No temporary or partial files (the atomic writers' names) anywhere under `root`."""
    leftovers = [p for p in root.rglob("*") if ".tmp" in p.name or ".partial" in p.name or "-ingest-" in p.name]
    assert not leftovers, leftovers
