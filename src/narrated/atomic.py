"""Atomic writes: a file appears under its final name whole, or not at all.

Every writer of the package (datasets, checkpoints, stage records, reports) goes through `atomic_path`:
the content is written to a temporary name in the final folder and renamed into place, so an interrupted
run never leaves a half-written file under a real name. `write_json` is the JSON record on top of it.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from narrated.errors import masked_record
from narrated.folders import created_mode


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, created_mode())  # mkstemp makes 0600 files; a new file follows the umask (0644 at 022)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write `data` as indented JSON, atomically, its secrets masked (`narrated.errors.masked_record`: a store URL's
    credentials, secret-named options), since records such as a run's config are shared with the data."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(masked_record(data), indent=2, sort_keys=True) + "\n", encoding="utf-8")
