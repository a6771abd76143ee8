"""What a `narrated train-policy` run into an existing ``--output/--name`` must share with the run there.

SB3's resume checkpoint (``resume/model.zip``) holds the network, the optimiser and the replay buffer but
not the settings that made them: resumed with another ``--reward`` (or gamma, learning rate, shaping...), a
run would go on training the old network on another objective and then write the new settings into the
policy's ``config.json`` as if they had made it. So a fresh run records its settings (`RECORD`, written
before the first step), and a run that would resume, or replace a finished policy, is refused when a setting
that changes what is trained differs from the record (or from the finished policy's ``config.json``). What
only says how long, where or how visibly to train (`UNTRAINED`) may change: more ``--timesteps`` is the
usual reason to resume.
"""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from narrated.atomic import write_json
from narrated.config.train_policy import Config
from narrated.errors import ConfigError, flag

#: The settings record of a run, in its folder.
RECORD = "run.json"

#: Settings that do not change what is trained: how long, where, how it is logged or shown, on which device.
UNTRAINED = ("timesteps", "output", "name", "runs_dir", "progress", "eval_every", "eval_episodes",
             "checkpoint_every", "device", "torch_threads")


def trained_settings(config: Config) -> dict[str, Any]:
    """The settings of `config` that change what is trained, as JSON would give them back (tuples as lists)."""
    values = {f.name: v for f, v in zip(fields(config), asdict(config).values(), strict=True)
              if f.name not in UNTRAINED}
    return json.loads(json.dumps(values, default=str))


def check_resumable(config: Config, out: Path, resumes: bool) -> None:
    """Refuse a run into `out` whose trained settings differ from what made the run there; record them first
    when the run starts afresh (`resumes` False).

    Raises:
        ConfigError: a setting differs from `out`'s record (when resuming) or from its finished policy's
            ``config.json``, naming the settings and what to do.
    """
    wanted = trained_settings(config)
    for source, recorded in _records(out, resumes):
        changed = [name for name, value in wanted.items() if name in recorded and recorded[name] != value]
        if changed:
            first = changed[0]
            more = f" (and {', '.join(flag(n) for n in changed[1:])})" if changed[1:] else ""
            doing = "resuming" if resumes else "replacing the finished policy"
            raise ConfigError(
                f"{out} was trained with {flag(first)} {_shown(recorded[first])}, not {_shown(wanted[first])}{more} "
                f"({source}); {doing} would mix two trainings: give the same settings to resume it, another "
                f"--name, or delete {out} to start again")
    if not resumes:
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / RECORD, wanted)


def _records(out: Path, resumes: bool) -> list[tuple[str, dict[str, Any]]]:
    """(where, settings) of what made `out`: its run record (when resuming) and its finished policy's config.
    A damaged run record is refused; a finished policy's config.json that does not read is left to its loader."""
    found = []
    candidates = [(out / RECORD, None)] if resumes else []
    candidates.append((out / "config.json", "config"))
    for path, key in candidates:
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            record = None
        record = record.get(key) if key and isinstance(record, dict) else record
        if isinstance(record, dict):
            found.append((path.name, record))
        elif key is None:  # the run's own record, damaged: what made the checkpoint cannot be known
            raise ConfigError(f"{path} is damaged, so the settings that made {out}'s resume checkpoint are unknown; "
                              f"delete {out} to train from the start, or train under another --name")
    return found


def _shown(value: Any) -> str:
    return "None" if value is None else str(value)
