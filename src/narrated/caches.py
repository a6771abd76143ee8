"""Cache entries read back checked: a damaged entry is built again with a note, never a traceback.

The reward benchmark's image sets, the reward-quality held-out sets and reproduce's shared datasets live in
cache folders (their names carry `narrated.cachekeys` tags). A kill, a full disk or a copy can leave such a
file truncated or a companion file missing; read back without a check it stops a long run with a raw
``BadZipFile`` or ``KeyError``, or worse, is used. `read_cached` loads an entry, and when loading raises what
damaged data raises (`DAMAGED`) it says so in one note and builds the entry again in its place.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

#: What loading a damaged entry raises: truncated npz/zip (BadZipFile, EOFError), not JSON or not UTF-8
#: (ValueError), an array or key missing or of another shape (KeyError, IndexError, TypeError, ValueError), a
#: companion file gone (FileNotFoundError). Other OS errors (permission, a full disk) are not damage: they stop
#: the run with their own line.
DAMAGED: tuple[type[BaseException], ...] = (ValueError, KeyError, IndexError, TypeError, EOFError,
                                             zipfile.BadZipFile, FileNotFoundError)


def read_cached(path: str | Path, load: Callable[[Path], T], build: Callable[[], T],
                save: Callable[[Path, T], None]) -> T:
    """The entry at `path`: ``load(path)``; when it is missing, ``build()``, saved with ``save(path, value)``;
    when loading fails as damaged data does (`DAMAGED`), a note on stdout names the file and the error, and the
    entry is built and saved again (`save` should write atomically, as `narrated.demos.format.atomic_path`)."""
    path = Path(path)
    if path.exists():
        try:
            return load(path)
        except DAMAGED as error:
            print(f"note: the cache entry {path} is damaged ({type(error).__name__}: {' '.join(str(error).split())});"
                  " building it again", flush=True)
    value = build()
    save(path, value)
    return value


def note_redone(folder: str | Path, summary: dict) -> None:
    """The note of a cached dataset that `narrated.demos.generate.generate_dataset` found damaged and repaired
    (its summary's ``redone``: one problem per video made again)."""
    redone = summary.get("redone") or []
    if redone:
        print(f"note: the cached dataset {folder} had {len(redone)} damaged video(s), made again (first: "
              f"{' '.join(str(redone[0]).split())})", flush=True)
