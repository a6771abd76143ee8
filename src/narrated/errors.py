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
import functools
import math
import numbers
import os
import re
import types
import typing
from collections.abc import Iterator, Mapping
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


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived (a scheduler, a container stop, a closed terminal): the run unwinds as on Ctrl-C.

    A `KeyboardInterrupt`, so that ``except Exception`` blocks let it pass and every clean-up that runs on
    Ctrl-C (staging folders removed, process pools terminated) runs here too; the CLI exits with
    ``128 + signal`` (`narrated.cli.main`).
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class BenchmarkError(NarratedError):
    """Some of a benchmark's runs failed (the others' rows are kept)."""

    exit_code = 1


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


_ARGUMENT_NAMES = contextvars.ContextVar("narrated_argument_names", default=False)


def flag(name: str) -> str:
    """The command-line spelling of a config field: ``image_size`` -> ``--image-size`` (inside `check_arguments`:
    the Python argument's own name, ``image_size``)."""
    return name if _ARGUMENT_NAMES.get() else "--" + name.replace("_", "-")


def _number(name: str, value: Any, integer: bool) -> float:
    kinds = numbers.Integral if integer else numbers.Real  # numpy's scalars too (the API gets them)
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
        if existing.is_symlink():  # exists() is False through a dangling or looping link
            raise PathError(f"{flag(name)} {path}: {existing} is a symbolic link that leads nowhere (dangling, or a "
                            "loop); fix or remove the link, or choose another " + flag(name))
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
    if kind == "file" and path.is_dir():
        raise PathError(f"{flag(name)} {path} is a folder, not a file{tail}")
    if kind == "file" and not (path.is_file() or path.is_fifo() or path.is_char_device()):  # a pipe is read as a stream
        raise PathError(f"{flag(name)} {path} is not a file (a socket or a block device){tail}")


def apart(out_name: str, out: str | os.PathLike, in_name: str, source: str | os.PathLike) -> None:
    """Raise `PathError` if output folder `out` is the input folder `source`, lies inside it or holds it (writing
    it would change or, with --overwrite, replace the input)."""
    if "://" in str(out) or "://" in str(source):
        return
    out_path, source_path = Path(out).resolve(), Path(source).resolve()
    if out_path == source_path or source_path in out_path.parents or out_path in source_path.parents:
        raise PathError(f"{flag(out_name)} {out} and {flag(in_name)} {source} overlap: the output would change the "
                        f"input; choose an {flag(out_name)} outside {source}")


def non_finite_tensor(state: Mapping[str, Any]) -> str | None:
    """The first floating tensor of a state dict (name -> torch tensor) holding NaN or infinity, described for an
    error line (``tensor 'scorer.0.weight' has 3 of 2048 values NaN or infinite``); None if all are finite.

    What a diverged training run saves: loaded without this check, it gives NaN rewards or a policy whose
    every Q-value ties. Asks the tensors themselves, so this module still imports no torch.
    """
    for name, tensor in state.items():
        if tensor.is_floating_point():
            bad = int((~tensor.isfinite()).sum())
            if bad:
                return f"tensor {name!r} has {bad} of {tensor.numel()} values NaN or infinite"
    return None


# ---------------------------------------------------------------------------------------------- secrets

#: What replaces a secret in every line, record and log: ``s3://***@bucket/...``.
MASK = "***"
#: Words that make an option or a URL query parameter a secret, wherever they stand in its name
#: (``aws_secret_access_key``, ``X-Amz-Signature``, ``client_secret``, ``sas_token``, ``password``).
SECRET_WORDS = {"secret", "password", "passwd", "pwd", "token", "signature", "sig", "credential", "credentials",
                "sas", "apikey", "auth", "authorization"}
#: First words of names ending in ``key`` / ``id`` that are credentials (``access_key``, ``aws_access_key_id``,
#: ``account_key``, ``private_key_id``); ``video_key`` is not one, nor ``key`` alone (a stage record's cache key),
#: though storage options' ``key`` is (`remember_secrets`).
_KEY_OWNERS = {"access", "secret", "api", "account", "private", "aws", "client", "storage"}
_USERINFO = re.compile(r"(?P<scheme>\b[A-Za-z][A-Za-z0-9+.-]*://)(?P<user>[^@\s\"']+)@")
_QUERY = re.compile(r"(?P<name>[?&;](?P<key>[A-Za-z0-9_.-]+)=)(?P<value>[^&;#\s\"']+)")
_PAIR = re.compile(r"(?P<name>[\"'](?P<key>[A-Za-z0-9_.-]+)[\"']\s*:\s*[\"'])(?P<value>[^\"']*)(?P<quote>[\"'])")
#: Secret values met this run (storage options, environment variables), masked wherever they appear in a line.
_KNOWN: set[str] = set()
#: Environment variables whose values are credentials (boto, gcsfs, azure, Hugging Face).
SECRET_VARIABLES = ("AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN", "AWS_SECURITY_TOKEN", "AZURE_STORAGE_KEY",
                    "AZURE_STORAGE_SAS_TOKEN", "AZURE_STORAGE_CONNECTION_STRING", "HF_TOKEN", "GOOGLE_OAUTH_TOKEN")


def is_secret_name(name: str) -> bool:
    """Whether an option or query parameter called `name` holds a secret (`SECRET_WORDS`, `_KEY_OWNERS`)."""
    words = [w.lower() for w in re.split(r"[_.\-\s]+|(?<=[a-z])(?=[A-Z])", name) if w]
    if not words:
        return False
    return bool(SECRET_WORDS & set(words)) or (len(words) > 1 and words[-1] in ("key", "id")
                                                and words[0] in _KEY_OWNERS)


def remember_secrets(options: Any) -> None:
    """Note the secret values of storage options (a dict, nested dicts and lists too), so that `mask_secrets`
    masks them wherever they show up (an error message quoting a request, a traceback)."""
    if isinstance(options, Mapping):
        for name, value in options.items():
            # "key" is s3fs's access key id: a secret among storage options, a plain word in other records
            if isinstance(value, str) and (is_secret_name(str(name)) or str(name) == "key") and len(value) >= 4:
                _KNOWN.add(value)
            else:
                remember_secrets(value)
    elif isinstance(options, (list, tuple)):
        for value in options:
            remember_secrets(value)


def remember_url(url: str) -> None:
    """Note the password of a URL (``scheme://user:password@host``) as a secret, and each ``/``-separated piece of it
    too: a password holding a ``/`` is split there by URL parsers, whose errors then quote a piece."""
    for match in _USERINFO.finditer(str(url)):
        password = match["user"].partition(":")[2]  # the user name is not a secret (and may be any word)
        if len(password) >= 4:
            _KNOWN.add(password)
        _KNOWN.update(piece for piece in password.split("/") if len(piece) >= 6)


def forget_secrets() -> None:
    """Forget the secret values noted so far (`remember_secrets`, `remember_url`): each CLI run notes its own."""
    _KNOWN.clear()


def mask_secrets(text: str) -> str:
    """`text` with its secrets replaced by `MASK`: a URL's credentials (``s3://key:secret@bucket`` ->
    ``s3://***@bucket``), secret query parameters (``?X-Amz-Signature=***``), secret ``"name": "value"`` pairs
    (storage options as JSON or a dict), and every secret value seen this run (`remember_secrets`, the variables
    of `SECRET_VARIABLES`)."""
    if not isinstance(text, str) or not text:
        return text
    text = _USERINFO.sub(lambda m: f"{m['scheme']}{MASK}@", text)
    text = _QUERY.sub(lambda m: m["name"] + (MASK if is_secret_name(m["key"]) else m["value"]), text)
    text = _PAIR.sub(lambda m: m["name"] + (MASK if is_secret_name(m["key"]) else m["value"]) + m["quote"], text)
    known = _KNOWN | {os.environ[v] for v in SECRET_VARIABLES if len(os.environ.get(v, "")) >= 4}
    for value in sorted(known, key=len, reverse=True):
        text = text.replace(value, MASK)
    return text


def masked_record(value: Any) -> Any:
    """A JSON-able record (a saved config, a summary) with `mask_secrets` applied to every string in it, and the
    values of secret-named keys replaced by `MASK`."""
    if isinstance(value, Mapping):
        return {key: MASK if isinstance(item, str) and item and is_secret_name(str(key)) else masked_record(item)
                for key, item in value.items()}
    if isinstance(value, list | tuple):  # a list either way in JSON (a NamedTuple cannot be rebuilt from items)
        return [masked_record(item) for item in value]
    return mask_secrets(value) if isinstance(value, str) else value


_LAYER = (1, 4096)

#: (least, most) of each size a checkpoint's config.json may give: read before torch builds the network, so a
#: damaged or hand-edited config (``"hidden": 1e9``, ``-3``, ``"64"``) is refused instead of asking torch for
#: terabytes or a negative tensor. As the CLI's --embed-dim / --hidden bound (`COUNT_LIMITS`).
CHECKPOINT_SIZES: dict[str, tuple[int, int]] = {
    "vocab_size": (2, 10_000_000), "embed_dim": _LAYER, "hidden": _LAYER, "scorer_hidden": _LAYER,
    "threshold_hidden": _LAYER, "progress_hidden": _LAYER, "word_vectors": (0, 4096), "goal_features": (0, 4096),
}


def size_problem(sizes: Any) -> str | None:
    """What is wrong with the sizes a checkpoint's config records (a mapping; the names of `CHECKPOINT_SIZES`
    it holds are checked), said for an error line; None if they are sane."""
    if not isinstance(sizes, Mapping):
        return f"the model's sizes are a {type(sizes).__name__}, not an object"
    for name, (least, most) in CHECKPOINT_SIZES.items():
        value = sizes.get(name, least)
        if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
            return f"{name} is {value!r}, not an integer in [{least}, {most}]"
    return None


def holds_policy_checkpoint(path: str | os.PathLike) -> bool:
    """Whether folder `path` holds a policy checkpoint (`narrated train-policy`: its config.json names an
    ``obs_mode``), read without loading it: reward-checkpoint options refuse one before any work."""
    record = Path(path) / "config.json"
    return "://" not in str(path) and record.is_file() and '"obs_mode"' in record.read_text(encoding="utf-8",
                                                                                            errors="replace")


# ---------------------------------------------------------------------------------------------- rules

#: The CLI and the configs check every field of these names (`check_fields`), whatever the command:
#: (kind, argument). Kinds: ``min`` (integer >= argument), ``pos`` (number > 0), ``unit`` (number in
#: [0, 1]), ``range`` (integer in [low, high]), ``choice`` (one of a tuple, or a non-empty tuple of them).
#: Upper bounds keep PyBullet and memory safe (a 100000-px render crashes Bullet).
FIELD_RULES: dict[str, tuple[str, Any]] = {
    **{name: ("min", 1) for name in (
        "videos", "workers", "n_envs", "timesteps", "rgb_timesteps", "epochs", "pretrain_epochs",
        "finetune_epochs", "batch_size", "rgb_batch_size", "k", "min_demos", "max_demos", "test_episodes",
        "eval_episodes", "curve_episodes", "train_freq", "gradient_steps", "rgb_gradient_steps",
        "target_update_interval", "exploration_every", "synthesis_samples", "embed_dim", "hidden",
        "buffer_size", "episodes", "relations_timesteps", "stride", "detect_stride", "keyframe_interval",
        "torch_threads")},
    **{name: ("min", 0) for name in (
        "seed", "eval_every", "curve_every", "checkpoint_every", "learning_starts", "narrated_negatives",
        "later_negatives", "ablation_seeds", "sweep_seeds", "reference_negatives", "any_negatives",
        "mined_negatives", "progress_epochs", "progress_negatives", "rollouts", "n_frames", "sentence_negatives")},
    "images": ("min", 2),
    "per_relation": ("min", 2),
    **{name: ("pos", None) for name in ("fps", "learning_rate", "lr", "margin", "pause")},
    **{name: ("unit", None) for name in (
        "bias", "exploration_initial", "exploration_decay", "exploration_final", "beside_spread", "shift",
        "min_probability", "detector_threshold")},
    "gamma": ("gamma", None),
    "shaping_scale": ("nonneg", None),
    "progress_scale": ("nonneg", None),
    "score_bce": ("nonneg", None),
    "image_size": ("range", (16, 1024)),
    "augment_shift": ("range", (0, 16)),
    "rgb_augment_shift": ("range", (0, 16)),
    "obs": ("choice", ("object", "rgb")),
    "reward": ("choice", ("oracle", "learned", "learned-dense")),
    "rewards": ("choice", ("oracle", "learned", "learned-dense")),
    "split": ("choice", ("seen", "unseen")),
    "negatives": ("choice", ("hard", "random")),
    "sweep": ("units", None),
    "seeds": ("seeds", None),
    "name": ("name", None),
    "video_id": ("name", None),
}

class CountLimit(typing.NamedTuple):
    """The largest value a count field accepts, and why (said in the refusal)."""

    most: int
    why: str


_SEED_RANGES = "larger counts would reach the seeds kept for evaluation (narrated.seeds)"
_STEPS = "the most --timesteps allows; a larger value is a typo"
_NEGATIVES = "negatives per positive; more only repeats the same few demonstrations"

#: Upper limits of counts, so that a typo (``--epochs 1000000000000``) is refused instead of running for days or
#: asking for all the memory. Each bound lies far above any setting in the paper or the benchmarks.
COUNT_LIMITS: dict[str, CountLimit] = {
    "videos": CountLimit(10_000, _SEED_RANGES),
    "episodes": CountLimit(1_000_000, _SEED_RANGES),
    "n_envs": CountLimit(64, _SEED_RANGES + "; and one simulator each"),
    "workers": CountLimit(64, "one process and one simulator each"),
    "images": CountLimit(1_000_000, "the static set is held in memory"),
    "per_relation": CountLimit(1_000_000, "the images are held in memory"),
    "timesteps": CountLimit(100_000_000, "the paper trains 100 000 steps; more is weeks of training"),
    "rgb_timesteps": CountLimit(100_000_000, "the paper trains 100 000 steps; more is weeks of training"),
    "relations_timesteps": CountLimit(100_000_000, "the paper trains 100 000 steps; more is weeks of training"),
    "min_demos": CountLimit(100, "demonstrations per video; a video of more would be hours long"),
    "max_demos": CountLimit(100, "demonstrations per video; a video of more would be hours long"),
    "buffer_size": CountLimit(10_000_000, "the replay buffer is allocated up front"),
    "batch_size": CountLimit(65_536, "a batch is held in memory at once"),
    "rgb_batch_size": CountLimit(65_536, "a batch is held in memory at once"),
    "embed_dim": CountLimit(4096, "a typo would ask torch for terabytes"),
    "hidden": CountLimit(4096, "a typo would ask torch for terabytes"),
    "seed": CountLimit(2**32 - 1, "numpy's and SB3's seeds are 32-bit"),
    "epochs": CountLimit(10_000, "the paper pretrains 30 and fine-tunes 15; more is days of training"),
    "pretrain_epochs": CountLimit(10_000, "the paper pretrains 30; more is days of training"),
    "finetune_epochs": CountLimit(10_000, "the paper fine-tunes 15; more is days of training"),
    "progress_epochs": CountLimit(10_000, "the default is 20; more is days of training"),
    "eval_episodes": CountLimit(100_000, "each is a simulated episode; the benchmarks use 50 to 200"),
    "test_episodes": CountLimit(100_000, "each is a simulated episode; the benchmarks use 50 to 200"),
    "curve_episodes": CountLimit(100_000, "each is a simulated episode; the benchmarks use 50 to 200"),
    "rollouts": CountLimit(100_000, "each is a simulated episode"),
    "synthesis_samples": CountLimit(100_000, "placements simulated per episode, held in memory"),
    "k": CountLimit(1000, "frames at each end of a demonstration; a demonstration has fewer"),
    "stride": CountLimit(100_000, "frames between detections; a video has fewer"),
    "detect_stride": CountLimit(100_000, "frames between detections; a video has fewer"),
    "train_freq": CountLimit(100_000_000, _STEPS),
    "gradient_steps": CountLimit(10_000, "gradient steps per update; each takes a batch"),
    "rgb_gradient_steps": CountLimit(10_000, "gradient steps per update; each takes a batch"),
    "target_update_interval": CountLimit(100_000_000, _STEPS),
    "exploration_every": CountLimit(100_000_000, _STEPS),
    "eval_every": CountLimit(100_000_000, _STEPS),
    "curve_every": CountLimit(100_000_000, _STEPS),
    "checkpoint_every": CountLimit(100_000_000, _STEPS),
    "learning_starts": CountLimit(100_000_000, _STEPS),
    "narrated_negatives": CountLimit(1000, _NEGATIVES),
    "later_negatives": CountLimit(1000, _NEGATIVES),
    "reference_negatives": CountLimit(1000, _NEGATIVES),
    "any_negatives": CountLimit(1000, _NEGATIVES),
    "mined_negatives": CountLimit(1000, _NEGATIVES),
    "sentence_negatives": CountLimit(1000, _NEGATIVES),
    "progress_negatives": CountLimit(1000, _NEGATIVES),
    "n_frames": CountLimit(10_000_000, "frames of one video, over 46 hours at 60 fps; a larger count is a damaged "
                                       "record or a typo"),
    "ablation_seeds": CountLimit(100, "each seed is a whole training run"),
    "seeds": CountLimit(100, "each seed is a whole training run"),
    "sweep_seeds": CountLimit(100, "each seed is a whole training run"),
    "fps": CountLimit(1000, "frames per second; a dataset above it is refused when it is read"),
    "keyframe_interval": CountLimit(100_000, "frames between keyframes; a video has fewer"),
    "torch_threads": CountLimit(1024, "threads of one process; more only adds switching"),
}


def check_fields(config: Any) -> None:
    """Check every field of a config dataclass that `FIELD_RULES` names, and every `Literal` field (a choice,
    or a tuple of choices) against its choices; raise `ConfigError` on the first bad one."""
    import dataclasses

    choices = _literal_fields(type(config))
    for field in dataclasses.fields(config):
        rule = FIELD_RULES.get(field.name)
        if rule is None and field.name in choices:
            rule = ("literal", choices[field.name])
        check_value(field.name, getattr(config, field.name), rule)


def check_value(name: str, value: Any, rule: tuple[str, Any] | None = None, limit_of: str | None = None) -> None:
    """Check one value by `rule` (default: `FIELD_RULES`'s rule of `name`) and by `COUNT_LIMITS`'s bound of
    `limit_of` (default `name`); None passes (an unset optional)."""
    rule = FIELD_RULES.get(name) if rule is None else rule
    if rule is None or value is None:
        return
    _apply(name, value, *rule)
    limit = COUNT_LIMITS.get(limit_of or name)
    if limit is not None and isinstance(value, numbers.Real) and not isinstance(value, bool) and value > limit.most:
        raise ConfigError(f"{flag(name)} must be at most {limit.most}, got {value}; {limit.why}")


def check_arguments(rules_of: Mapping[str, str] | None = None, **values: Any) -> None:
    """Check Python API arguments by the rules the CLI checks its flags with (`FIELD_RULES`, `COUNT_LIMITS`), so
    a function and its command refuse the same values; messages name the argument (``shaping_scale must be a
    finite number, got nan``). `rules_of` maps an argument to the field whose rules it follows (``{"obs_mode":
    "obs"}``)."""
    token = _ARGUMENT_NAMES.set(True)
    try:
        for name, value in values.items():
            field = (rules_of or {}).get(name, name)
            rule = FIELD_RULES.get(field)
            if rule is None:
                raise ValueError(f"no rule for argument {name!r} in narrated.errors.FIELD_RULES")
            check_value(name, value, rule, limit_of=field)
    finally:
        _ARGUMENT_NAMES.reset(token)


@functools.cache
def _literal_fields(cls: type) -> dict[str, tuple]:
    """{field: choices} of a dataclass's fields typed ``Literal[...]``, ``Literal[...] | None`` or
    ``tuple[Literal[...], ...]`` (a dataclass does not check its types; tyro does, for the CLI only)."""
    try:
        hints = typing.get_type_hints(cls)
    except (NameError, TypeError):  # an annotation that cannot be resolved here: no choices to check
        return {}
    return {name: choices for name, hint in hints.items() if (choices := _literal_choices(hint))}


def _literal_choices(hint: Any) -> tuple:
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return typing.get_args(hint)
    if origin is tuple and len(typing.get_args(hint)) == 2 and typing.get_args(hint)[1] is Ellipsis:
        return _literal_choices(typing.get_args(hint)[0])
    if origin in (typing.Union, types.UnionType):
        return tuple(c for arg in typing.get_args(hint) if arg is not type(None) for c in _literal_choices(arg))
    return ()


def _apply(name: str, value: Any, kind: str, argument: Any) -> None:
    if kind == "min":
        at_least(name, value, argument)
    elif kind == "pos":
        positive(name, value)
    elif kind == "unit":
        between(name, value, 0, 1, integer=False)
    elif kind == "gamma":
        between(name, value, 0, 1, integer=False, low_open=True, why="it is the discount factor")
    elif kind == "nonneg":
        at_least(name, value, 0, integer=False)
    elif kind == "range":
        between(name, value, *argument)
        if name == "image_size" and value % 2:
            raise ConfigError(f"{flag(name)} must be even (the H.264 encoder needs even sizes), got {value}; "
                              f"try {value + 1}")
    elif kind == "choice":
        if isinstance(value, str):
            one_of(name, value, argument)
        else:
            non_empty(name, tuple(value), argument)
    elif kind == "literal":  # a Literal field: each value one of the choices (an empty tuple is fine)
        if isinstance(value, str):
            one_of(name, value, argument)
        elif len(value) > 0:
            non_empty(name, tuple(value), argument)
    elif kind == "units":
        for item in value:
            between(name, item, 0, 1, integer=False)
    elif kind == "seeds":
        _check_seeds(name, value)
    elif kind == "name":
        plain_name(value, flag(name))


def _check_seeds(name: str, value: Any) -> None:
    if isinstance(value, int) and not isinstance(value, bool):  # a count of seeds
        at_least(name, value, 1)
        return
    values = tuple(value)
    if not values:
        raise ConfigError(f"{flag(name)} is empty: give at least one seed, e.g. {flag(name)} 0 1 2")
    for item in values:
        at_least(name, item, 0)
    if len(set(values)) != len(values):
        raise ConfigError(f"{flag(name)} repeats a seed ({', '.join(map(str, values))}); give each seed once")


#: Path fields the CLI checks before a command starts (`check_paths`): output folders must be creatable
#: and writable, inputs must exist. (kind, hint).
PATH_RULES: dict[str, tuple[str, str]] = {
    **{name: ("out", "") for name in ("out", "output", "runs", "runs_dir", "cache")},
    "data": ("dir", "create a dataset with `narrated generate` or `narrated ingest`"),
    "init": ("dir", "train one with `narrated pretrain`, or pass --init None to train from scratch"),
    "pretrained": ("dir", "train one with `narrated pretrain`"),
    "finetuned": ("dir", "train one with `narrated finetune`"),
    "policy": ("dir", "train one with `narrated train-policy`"),
    "visual_genome": ("dir", "give the folder holding relationships.json and image_data.json"),
    "static": ("file", "it is written by `narrated pretrain` as static.npz"),
    "transcript": ("file", "check the --transcript path"),
}


#: URL schemes that cannot hold an output: fsspec opens them, but what is written there does not outlive the command
#: or cannot be written at all.
UNWRITABLE_SCHEMES: dict[str, str] = {
    "memory": "keeps files in this process's memory only: they vanish when the command exits",
    **{scheme: "is read-only (fsspec reads it but cannot write it)" for scheme in (
        "http", "https", "github", "git", "zip", "tar", "libarchive", "data", "reference", "ftp+ro")},
}


def output_url(name: str, url: str) -> None:
    """Raise `PathError` if store URL `url` cannot hold an output (`UNWRITABLE_SCHEMES`), or names no place at all
    (``s3://``)."""
    scheme, _, rest = url.partition("://")
    scheme = scheme.lower()
    if not rest.strip("/"):
        raise PathError(f"{flag(name)} {url} names no bucket or folder after {scheme}://; give one, e.g. "
                        f"{scheme}://bucket/folder")
    for part in re.split(r"::|\+", scheme):  # "simplecache::memory://": the store under a cache counts
        if part in UNWRITABLE_SCHEMES:
            raise PathError(f"{flag(name)} {mask_secrets(url)}: a {part}:// store {UNWRITABLE_SCHEMES[part]}; write "
                            "to a local folder or a persistent store (s3://, gs://, file://)")


def _utf8_path(name: str, path: str | os.PathLike) -> None:
    """Raise `PathError` if `path` is not UTF-8 (its bytes reached Python as surrogates): pyarrow and ffmpeg take
    UTF-8 paths only, so the run would fail at its first table, after the work before it."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError as error:
        byte = os.fsencode(os.fspath(path))[error.start:error.start + 1]
        raise PathError(f"{flag(name)} {os.fspath(path)!a} is not UTF-8 (byte 0x{byte.hex()} at {error.start}); "
                        "pyarrow and ffmpeg need UTF-8 paths: rename the folder or choose another") from None


#: A URL that went through `pathlib.Path`, which folds ``scheme://`` to ``scheme:/`` (an option typed `Path`).
_COLLAPSED_URL = re.compile(r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*(?:::[A-Za-z][A-Za-z0-9+.-]*)*):(?:/+(?=[^/])|$)")


def check_paths(config: Any) -> None:
    """Check the config's path fields named in `PATH_RULES`; raise `PathError` on the first bad one."""
    import dataclasses

    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if field.name == "video" and isinstance(value, Path):  # instruct: an output file
            output_folder("video", value.parent)
            if value.is_dir():
                raise PathError(f"--video {value} is a folder; give a file name such as rollout.mp4")
            continue
        rule = PATH_RULES.get(field.name)
        if rule is None or value is None or not isinstance(value, (str, os.PathLike)):
            continue
        _utf8_path(field.name, value)
        if isinstance(value, Path) and _COLLAPSED_URL.match(str(value)):
            url = _COLLAPSED_URL.sub(r"\g<scheme>://", str(value), count=1)
            raise PathError(mask_secrets(f"{flag(field.name)} {url} is a URL, but this command takes a local path "
                                         f"there (read as a path it names a local folder {str(value).split('/')[0]!r});"
                                         " give a local folder"))
        if str(value).startswith("file://"):  # a local folder as a URL (narrated.storage)
            value = Path(str(value)[len("file://"):])
        elif "://" in str(value):  # a store URL: the store checks it when the command opens it
            remember_url(str(value))
            if rule[0] == "out":
                output_url(field.name, str(value))
            continue
        kind, hint = rule
        if kind == "out":
            output_folder(field.name, value)
        else:
            input_path(field.name, value, kind, hint)
