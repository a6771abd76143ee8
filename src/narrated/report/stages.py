"""Cached pipeline stages: each stage's output folder is keyed by its configuration.

A stage's folder holds ``stage.json`` once it has finished, with the key (a hash of its parameters,
the keys of the stages it reads, and the narrated version), its wall time and its results. Running a
pipeline again skips every stage whose ``stage.json`` key matches; a stage that was interrupted (its
folder exists without a matching ``stage.json``) is wiped and restarted; ``force`` redoes named stages.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from narrated.demos.format import atomic_path
from narrated.errors import ConfigError


@dataclass
class StageContext:
    """What a running stage gets.

    Attributes:
        folder: the stage's own output folder (empty at start).
        inputs: the results of the stages it depends on, by name.
        params: its parameters.
        advance: call with a fraction in [0, 1] to report progress.
    """

    folder: Path
    inputs: dict[str, dict[str, Any]]
    params: dict[str, Any]
    advance: Callable[[float], None] = lambda fraction: None


@dataclass
class Stage:
    """One step of a pipeline.

    Attributes:
        name: unique name (also its folder name and the name `--force` takes).
        run: the work; returns JSON-able results (paths as strings relative to the stage folder or absolute).
        params: JSON-able parameters that decide its output (the cache key).
        depends: names of earlier stages whose results it reads.
        estimate_s: expected wall time, for the time-left display before it has run.
        locations: names of `params` that say where files are (a cache folder), not what the stage makes:
            left out of the key, so a copied or moved output folder keeps its cached stages.
    """

    name: str
    run: Callable[[StageContext], dict[str, Any]]
    params: dict[str, Any] = field(default_factory=dict)
    depends: tuple[str, ...] = ()
    estimate_s: float = 60.0
    locations: tuple[str, ...] = ()


@dataclass
class StageResult:
    name: str
    key: str
    wall_s: float
    results: dict[str, Any]
    cached: bool
    folder: Path


def stage_key(stage: Stage, upstream: dict[str, str], version: str) -> str:
    """The cache key of a stage: hash of its parameters, its inputs' keys and the version."""
    params = {k: v for k, v in stage.params.items() if k not in stage.locations}
    blob = json.dumps({"params": params, "upstream": upstream, "version": version}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_pipeline(
    stages: list[Stage],
    root: str | Path,
    force: tuple[str, ...] = (),
    on_progress: Callable[[str, float, float], None] | None = None,
    version: str = "",
    anchor: str | Path | None = None,
) -> dict[str, StageResult]:
    """Run stages in order under ``root/<name>``, skipping those already done with the same key.

    Args:
        stages: in dependency order.
        root: the folder holding one subfolder per stage.
        force: names of stages to redo even if cached.
        on_progress: called as (stage name, fraction of the stage done, estimated seconds left overall).
        version: mixed into every key (e.g. the package version).
        anchor: the folder that paths in results are stored relative to (default `root`), so that the
            whole output folder can be copied or moved and its finished stages are still found.
    """
    names = [s.name for s in stages]
    unknown = [f for f in force if f not in names]
    if unknown:
        raise ConfigError(f"--force names unknown stage(s) {', '.join(unknown)}; stages are {', '.join(names)}")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    anchors = _anchors(Path(anchor) if anchor is not None else root)
    done: dict[str, StageResult] = {}
    remaining = {s.name: s.estimate_s for s in stages}
    for stage in stages:
        missing = [d for d in stage.depends if d not in done]
        if missing:
            raise ValueError(f"stage {stage.name} depends on {missing}, which do not run before it")
        key = stage_key(stage, {d: done[d].key for d in stage.depends}, version)
        folder = root / stage.name
        record_path = folder / "stage.json"
        record = _read_record(record_path)
        if record is not None and record.get("key") == key and stage.name not in force:
            results = _relocate(record["results"], {PLACEHOLDER: anchors[0]})
            done[stage.name] = StageResult(stage.name, key, record["wall_s"], results, True, folder)
            remaining[stage.name] = 0.0
            if on_progress:
                on_progress(stage.name, 1.0, sum(remaining.values()))
            continue
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        start = time.perf_counter()

        def advance(fraction: float, _stage=stage, _start=start) -> None:
            fraction = min(max(fraction, 0.0), 1.0)
            elapsed = time.perf_counter() - _start
            if fraction > 0.02:
                remaining[_stage.name] = elapsed / fraction * (1 - fraction)
            else:
                remaining[_stage.name] = max(0.0, _stage.estimate_s - elapsed)
            if on_progress:
                on_progress(_stage.name, fraction, sum(remaining.values()))

        advance(0.0)
        results = stage.run(StageContext(folder, {d: done[d].results for d in stage.depends}, stage.params, advance))
        wall = time.perf_counter() - start
        remaining[stage.name] = 0.0
        advance(1.0)
        record = {"key": key, "wall_s": wall, "params": _relocate(stage.params, dict.fromkeys(anchors, PLACEHOLDER)),
                  "results": _relocate(results, dict.fromkeys(anchors, PLACEHOLDER))}
        with atomic_path(record_path) as tmp:  # written last, whole: a stage with it has finished
            tmp.write_text(json.dumps(record, indent=2, sort_keys=True, default=str), encoding="utf-8")
        done[stage.name] = StageResult(stage.name, key, wall, results, False, folder)
    return done


#: How a path inside the anchor folder is stored in ``stage.json``.
PLACEHOLDER = "$OUT"


def _anchors(anchor: Path) -> list[str]:
    """The spellings of the anchor folder that paths may start with: as given, and resolved."""
    return list(dict.fromkeys([str(anchor), str(anchor.resolve())]))


def _relocate(value: Any, prefixes: dict[str, str]) -> Any:
    """`value` with every string that is, or starts with, a key of `prefixes` + "/" rewritten to its value."""
    if isinstance(value, str):
        for old, new in prefixes.items():
            if value == old or value.startswith(old.rstrip(os.sep) + os.sep):
                return new + value[len(old.rstrip(os.sep)):]
        return value
    if isinstance(value, dict):
        return {k: _relocate(v, prefixes) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_relocate(v, prefixes) for v in value]
    return value


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
