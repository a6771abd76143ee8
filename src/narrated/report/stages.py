"""Cached pipeline stages: each stage's output folder is keyed by its configuration and its code.

A stage's folder holds ``stage.json`` once it has finished, with the key (a hash of its parameters,
the code its `Stage.run` reaches through imports (`narrated.cachekeys.code_digest`), the keys of the
stages it reads, and the narrated version), its wall time and its results. Running a pipeline again
skips every stage whose ``stage.json`` key matches; a stage that was interrupted (its folder exists
without a matching ``stage.json``) is wiped and restarted; ``force`` redoes named stages. A stage may
return a dataclass (`Stage.result_type`): it is stored as JSON and given back as that type, cached or
not.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from narrated.atomic import atomic_path
from narrated.cachekeys import Entry, code_digest, plain, settings_digest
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
    inputs: dict[str, Any]
    params: Any
    advance: Callable[[float], None] = lambda fraction: None


@dataclass
class Stage:
    """One step of a pipeline.

    Attributes:
        name: unique name (also its folder name and the name `--force` takes).
        run: the work; returns JSON-able results, a dict or a `result_type` dataclass (paths as strings
            relative to the stage folder or absolute).
        params: the parameters that decide its output (the cache key): a JSON-able dict or a dataclass.
        depends: names of earlier stages whose results it reads.
        estimate_s: expected wall time, for the time-left display before it has run.
        locations: top-level names of dict `params` that say where files are (a cache folder), not what the
            stage makes: left out of the key, so a copied or moved output folder keeps its cached stages.
        sources: code it runs besides what `run` reaches (functions or module names; see
            `narrated.cachekeys.code_digest`): the code `run` and these reach is part of the key, so editing it
            re-runs the stage. Nothing is listed by hand for `run` itself.
        result_type: the dataclass `run` returns, rebuilt from ``stage.json`` when the stage is cached.
    """

    name: str
    run: Callable[[StageContext], Any]
    params: Any = field(default_factory=dict)
    depends: tuple[str, ...] = ()
    estimate_s: float = 60.0
    locations: tuple[str, ...] = ()
    sources: tuple[Entry, ...] = ()
    result_type: type | None = None


@dataclass
class StageResult:
    name: str
    key: str
    wall_s: float
    results: Any
    cached: bool
    folder: Path


def _settings(params: Any, locations: tuple[str, ...] = ()) -> Any:
    params = plain(params)
    if isinstance(params, dict):
        return {k: v for k, v in params.items() if k not in locations}
    return params


def stage_key(stage: Stage, upstream: dict[str, str], version: str, root: str | Path | None = None) -> str:
    """The cache key of a stage: hash of its parameters, its code, its inputs' keys and the version.

    `root` is the folder holding the narrated source to read (default: the one imported), for tests that edit
    a copy.
    """
    return settings_digest({"params": _settings(stage.params, stage.locations), "upstream": upstream,
                            "version": version, "source": code_digest(stage.run, *stage.sources, root=root)})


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

    def report(name: str, fraction: float) -> None:
        if on_progress:
            on_progress(name, fraction, sum(remaining.values()))

    for stage in stages:
        missing = [d for d in stage.depends if d not in done]
        if missing:
            raise ValueError(f"stage {stage.name} depends on {missing}, which do not run before it")
        key = stage_key(stage, {d: done[d].key for d in stage.depends}, version)
        folder = root / stage.name
        cached = None if stage.name in force else finished_stage(stage, key, folder, anchors[0])
        if cached is not None:
            done[stage.name] = cached
            remaining[stage.name] = 0.0
            report(stage.name, 1.0)
            continue
        done[stage.name] = _run_stage(stage, key, folder, {d: done[d].results for d in stage.depends}, anchors,
                                      remaining, report)
    return done


def _run_stage(stage: Stage, key: str, folder: Path, inputs: dict[str, Any], anchors: list[str],
               remaining: dict[str, float], report: Callable[[str, float], None]) -> StageResult:
    """Run one stage in a fresh `folder` and write its ``stage.json`` last, whole."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    start = time.perf_counter()

    def advance(fraction: float) -> None:
        fraction = min(max(fraction, 0.0), 1.0)
        elapsed = time.perf_counter() - start
        if fraction > 0.02:
            remaining[stage.name] = elapsed / fraction * (1 - fraction)
        else:
            remaining[stage.name] = max(0.0, stage.estimate_s - elapsed)
        report(stage.name, fraction)

    advance(0.0)
    results = stage.run(StageContext(folder, inputs, stage.params, advance))
    wall = time.perf_counter() - start
    remaining[stage.name] = 0.0
    advance(1.0)
    to_placeholder = dict.fromkeys(anchors, PLACEHOLDER)
    stored = _relocate(_settings(results), to_placeholder)
    record = {"key": key, "wall_s": wall, "params": _relocate(_settings(stage.params), to_placeholder),
              "results": stored, "files": _named_files(stored, anchors[0])}
    with atomic_path(folder / "stage.json") as tmp:  # a stage with it has finished
        tmp.write_text(json.dumps(record, indent=2, sort_keys=True, default=str), encoding="utf-8")
    return StageResult(stage.name, key, wall, results, False, folder)


def _typed(stage: Stage, stored: Any) -> Any:
    """Results read back from ``stage.json``, as the stage's `result_type` when it has one."""
    return stage.result_type(**stored) if stage.result_type is not None else stored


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


def finished_stage(stage: Stage, key: str, folder: Path, anchor: str) -> StageResult | None:
    """The cached result of `stage` when ``folder/stage.json`` records it finished with `key`; None: run it.

    What is read back is checked before it is used: a record that does not parse as a JSON object, lacks its
    key, a finite wall time or its results, whose results do not rebuild as the stage's `Stage.result_type`, or
    one of whose ``files`` is gone (the paths under the output folder that its results named and that existed
    when it finished), is damaged: a note says which and why,
    and the stage runs again (never a traceback, never taken as finished). A record of another key (other
    settings or code) is out of date, not damaged: the stage runs again without a note.
    """
    path = folder / "stage.json"
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        problem = _record_problem(record)
        if problem is None and record["key"] != key:
            return None
        results = None if problem else _typed(stage, _relocate(record["results"], {PLACEHOLDER: anchor}))
    except (OSError, ValueError) as error:  # unreadable, not UTF-8, not JSON
        problem = f"cannot be read ({type(error).__name__}: {error})"
    except TypeError as error:  # results that are not the stage's result type's fields
        problem = f"its results are not those of the stage ({error})"
    if problem is None:
        problem = _missing_file(record.get("files", []), anchor)
    if problem is not None:
        print(f"note: {path} is damaged: {' '.join(problem.split())}; running stage {stage.name} again", flush=True)
        return None
    return StageResult(stage.name, key, float(record["wall_s"]), results, True, folder)


def _record_problem(record: Any) -> str | None:
    """What makes a parsed ``stage.json`` unusable, or None."""
    if not isinstance(record, dict):
        return f"it holds a JSON {type(record).__name__}, not an object"
    missing = [name for name in ("key", "wall_s", "results") if name not in record]
    if missing:
        return f"it has no {', '.join(missing)}"
    wall = record["wall_s"]
    if not isinstance(record["key"], str) or isinstance(wall, bool) or not isinstance(wall, int | float) \
            or not math.isfinite(wall) or wall < 0:
        return f"its key or wall time is not what a finished stage writes ({record['key']!r}, {wall!r})"
    return None


def _named_files(stored: Any, anchor: str) -> list[str]:
    """The ``$OUT/...`` paths in stored results that exist now (for ``stage.json``'s ``files``)."""
    if isinstance(stored, str):
        inside = stored.startswith(PLACEHOLDER + os.sep)
        return [stored] if inside and Path(anchor + stored[len(PLACEHOLDER):]).exists() else []
    values = stored.values() if isinstance(stored, dict) else stored if isinstance(stored, list) else ()
    return list(dict.fromkeys(path for value in values for path in _named_files(value, anchor)))


def _missing_file(files: Any, anchor: str) -> str | None:
    """The first of a record's ``files`` that is gone, said as a problem (None: all there)."""
    if not isinstance(files, list) or not all(isinstance(path, str) for path in files):
        return f"its files are not a list of paths ({files!r:.80})"
    gone = next((path for path in files if not Path(anchor + path[len(PLACEHOLDER):]).exists()), None)
    return None if gone is None else f"it names {gone}, which is gone"
