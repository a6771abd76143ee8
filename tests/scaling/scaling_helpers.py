"""Helpers of the scale-out tests (imported by name: pytest puts this folder on sys.path)."""

from __future__ import annotations

import json
from pathlib import Path

#: Settings of the tiny datasets these tests make (2 demonstrations a video, 48 px).
SMALL = {"min_demos": 2, "max_demos": 2, "image_size": 48}


def without_out(info: bytes) -> bytes:
    """meta/info.json without the run's own --out (the one field two runs into two places differ in)."""
    data = json.loads(info)
    data["config"].pop("out")
    return json.dumps(data, sort_keys=True).encode()


def dataset_files(root: Path) -> dict[str, bytes]:
    """Every file of a local dataset by relative path (meta/info.json `without_out`)."""
    files = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    files["meta/info.json"] = without_out(files["meta/info.json"])
    return files
