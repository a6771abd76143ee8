"""Whole-folder outputs made atomically: check the target folder, build beside it, rename it into place.

Used by `narrated ingest`, `narrated export --format lerobot` and `narrated record`: on any error nothing
half-written is left at the target, and an existing target is only replaced (with ``overwrite``) once the
new folder is complete.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from narrated.errors import PathError


def check_out(out: Path, overwrite: bool, error: type[Exception] = PathError) -> None:
    """Refuse (raise `error`) an `out` that is a file, or a folder holding files without `overwrite`."""
    if out.exists() and not out.is_dir():
        raise error(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise error(f"{out}: already holds files; choose another --out or pass --overwrite")
    if overwrite and out.is_dir() and any(out.iterdir()) and not _replaceable(out):
        raise error(f"{out}: holds files that are not a dataset (no meta/info.json or Minari metadata), and "
                    "--overwrite only replaces a dataset; choose another --out or empty it yourself")


def _replaceable(out: Path) -> bool:
    """Whether `out` is an output `--overwrite` may replace: a dataset (``meta/info.json``: narrated, LeRobot) or a
    Minari datasets folder (``<namespace>/namespace_metadata.json``)."""
    return (out / "meta" / "info.json").is_file() or any(out.glob("*/namespace_metadata.json"))


def move_into_place(staging: Path, out: Path, overwrite: bool, error: type[Exception] = PathError) -> None:
    """Rename the finished folder `staging` onto `out` (checked again); a replaced `out` is deleted after."""
    check_out(out, overwrite, error)
    old = None
    if out.is_dir():
        old = out.with_name(f".{out.name}.replaced-{staging.name.rsplit('-', 1)[-1]}")
        out.rename(old)
    staging.rename(out)
    if old is not None:
        shutil.rmtree(old)


@contextmanager
def staged_folder(out: Path, overwrite: bool, label: str, error: type[Exception] = PathError) -> Iterator[Path]:
    """Yield a fresh folder beside `out` (``.<name>.<label>-XXXX``); move it onto `out` if the block succeeds.

    Whatever happens, the staging folder is gone afterwards.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.{label}-", dir=out.parent))
    try:
        yield staging
        move_into_place(staging, out, overwrite, error)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
