"""The `narrated` command line. Thin: each command is a frozen config dataclass, parsed by tyro (so `--help`
is the documentation), then handed to one function of its stage, ``run(config)``.

A stage adds its command with one line in `COMMANDS`: ``"name": Command("config.module", "module:function")``.
The config module (`narrated.config`) defines ``Config`` and imports nothing heavy, so building the parser
(``narrated --help``) never imports torch or PyBullet; the stage's module, with its heavy dependencies at the
top, is imported only when its command runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import functools
import importlib
import io
import os
import re
import shutil
import signal
import sys
import threading
import traceback
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import tyro

from narrated.errors import (
    COUNT_LIMITS,
    PATH_RULES,
    ConfigError,
    NarratedError,
    PathError,
    Terminated,
    check_fields,
    check_paths,
    deferred_validation,
    flag,
    forget_secrets,
    mask_secrets,
)
from narrated.folders import output_lock
from narrated.storage import is_remote, local_folder
from narrated.threads import thread_errors


class Command(NamedTuple):
    """A command: the module of its ``Config`` and the ``"module:function"`` that runs it."""

    config: str
    run: str

    def function(self) -> Callable:
        """The function that runs the command (its module imported now)."""
        module, name = self.run.split(":")
        return getattr(importlib.import_module(module), name)


COMMANDS: dict[str, Command] = {
    "generate": Command("narrated.config.generate", "narrated.demos.generate:run"),
    "train-policy": Command("narrated.config.train_policy", "narrated.policy.train:run"),
    "benchmark-policies": Command("narrated.config.benchmark_policies", "narrated.policy.benchmark:run"),
    "instruct": Command("narrated.config.instruct", "narrated.policy.instruct:run"),
    "pretrain": Command("narrated.config.pretrain", "narrated.reward.pretrain:run"),
    "finetune": Command("narrated.config.finetune", "narrated.reward.finetune:run"),
    "benchmark-rewards": Command("narrated.config.benchmark_rewards", "narrated.reward.benchmark:run"),
    "benchmark-reward-quality": Command("narrated.config.benchmark_reward_quality",
                                        "narrated.policy.reward_quality:run"),
    "plot": Command("narrated.config.plot", "narrated.reward.plot:run"),
    "score-frames": Command("narrated.config.score_frames", "narrated.reward.frames:run"),
    "ingest": Command("narrated.config.ingest", "narrated.demos.ingest:run"),
    "export": Command("narrated.config.export", "narrated.demos.export:run"),
    "record": Command("narrated.config.record", "narrated.policy.record:run"),
    "detect": Command("narrated.config.detect", "narrated.detect.command:run"),
    "reproduce": Command("narrated.config.reproduce", "narrated.report.reproduce:run"),
}

# Two-word commands, so that `narrated benchmark rewards` reads naturally.
_GROUPS = {"benchmark"}


# Short flags that stand for a choice: `narrated reproduce --quick` is `--budget quick`.
_FLAG_ALIASES = {"reproduce": {"--quick": ("--budget", "quick"), "--full": ("--budget", "full")}}


def _normalise_argv(argv: list[str]) -> list[str]:
    if len(argv) >= 2 and argv[0] in _GROUPS and not argv[1].startswith("-"):
        argv = [f"{argv[0]}-{argv[1]}", *argv[2:]]
    aliases = _FLAG_ALIASES.get(argv[0], {}) if argv else {}
    return [part for arg in argv for part in aliases.get(arg, (arg,))]


def main(argv: list[str] | None = None) -> None:
    """Entry point of the `narrated` script: parse, validate, run, inside one error boundary.

    Args:
        argv: the arguments (default ``sys.argv[1:]``); ``--debug`` (or ``NARRATED_DEBUG=1``) anywhere
            shows tracebacks of user errors too.

    Raises:
        SystemExit: always, except after a successful command called in-process: 0 for ``--help``,
            `NarratedError.exit_code` (2) for a user mistake, 1 for an OS error or a bug, 130 on Ctrl-C,
            128 + n on signal n of `STOP_SIGNALS` (143 for SIGTERM, 129 for SIGHUP).
    """
    argv = _normalise_argv(list(sys.argv[1:] if argv is None else argv))
    debug = "--debug" in argv or os.environ.get("NARRATED_DEBUG", "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]
    command = argv[0] if argv and argv[0] in COMMANDS else None
    forget_secrets()  # this run's storage options and URLs note their own (narrated.errors.mask_secrets)
    _print_names_as_given()
    try:
        with stop_on_signals(), thread_errors() as background:
            _refuse_empty_paths(argv)
            config, name = _parse(argv, command)
            _prepare(config)
            with _output_locked(config, name):
                COMMANDS[name].function()(config)
            background.raise_first()  # e.g. TensorBoard's writer thread on a full disk: the run did not succeed
    except SystemExit as error:
        raise _exit_from(error, command) from None
    except BrokenPipeError:  # our stdout was closed (`narrated ... | head`): stop quietly, as Unix tools do
        _quiet_stdout()
        raise SystemExit(141) from None
    except Terminated as error:
        _fail(command, f"terminated by {signal.Signals(error.signum).name}; run the same command again to resume or "
                       "redo it", 128 + error.signum, debug)
    except KeyboardInterrupt:
        _fail(command, "interrupted; run the same command again to resume or redo it", 130, debug)
    except BaseException as error:  # noqa: BLE001  (the boundary: every error leaves here as one line)
        code, message = describe(error)
        if code is None:
            _print_traceback()
            _fail(command, f"internal error, a bug in narrated (not in your input): {type(error).__name__}: "
                           f"{error}; please report it with the traceback above", 1, debug=False)
        _fail(command, message, code, debug)


#: Signals that stop a run as Ctrl-C does: what schedulers and ``docker stop`` send (SIGTERM) and what a closed
#: terminal sends (SIGHUP).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within this block each of `STOP_SIGNALS` raises `narrated.errors.Terminated` in the main thread, so the run
    unwinds as on Ctrl-C: ``finally`` blocks remove staging folders, a process pool's exit terminates its
    workers. The previous handlers come back afterwards (in-process callers keep theirs); a signal that was
    ignored (``nohup`` ignores SIGHUP) stays ignored; outside the main thread nothing changes (Python
    delivers signals to the main thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.getsignal(number) for number in STOP_SIGNALS}
    for number, handler in previous.items():
        if handler is not signal.SIG_IGN:
            signal.signal(number, _terminate)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)


def _terminate(signum: int, frame: object) -> None:
    # Further stop signals are ignored from here on: the clean-up the first one started must not be cut short
    # (a scheduler that wants it faster sends SIGKILL).
    for number in STOP_SIGNALS:
        signal.signal(number, signal.SIG_IGN)
    raise Terminated(signum)


def _parse(argv: list[str], command: str | None):
    """The command's config and name; tyro's multi-line usage errors become one line."""
    configs = {name: show_bounds(importlib.import_module(entry.config).Config) for name, entry in COMMANDS.items()}
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured), deferred_validation(), _readable_width():
            config = tyro.extras.subcommand_cli_from_dict(
                configs,
                args=argv,
                prog="narrated",
                description="Reward learning from narrated demonstrations.",
            )
    except SystemExit as error:
        if error.code in (0, None):
            sys.stderr.write(captured.getvalue())
            raise
        raise SystemExit(_line(command, _usage_message(captured.getvalue(), command))) from None
    for name, config_class in configs.items():
        if type(config) is config_class:
            return config, name
    raise AssertionError(f"no command takes a {type(config).__name__}")


#: The narrowest terminal tyro formats help for: at a width of a few columns its wrapping never ends (an upstream
#: tyro bug: `COLUMNS=5 narrated generate --help` grew without bound); tyro's own tables assume 40.
MIN_HELP_WIDTH = 40


@contextlib.contextmanager
def _readable_width() -> Iterator[None]:
    """Within this block a terminal narrower than `MIN_HELP_WIDTH` (``COLUMNS``, or the real one) reads as that
    wide, for tyro's help and error boxes; ``COLUMNS`` is put back afterwards."""
    if shutil.get_terminal_size().columns >= MIN_HELP_WIDTH:
        yield
        return
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(MIN_HELP_WIDTH)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = previous


def show_bounds(cls: type) -> type:
    """`cls`, its fields that `narrated.errors.COUNT_LIMITS` bounds annotated so that ``--help`` shows the bound after
    the default (``(default: 15; at most 10000)``), nested configs' fields too; returns `cls` itself (the CLI still
    builds that class). The bound is read from `COUNT_LIMITS`, the table the check uses, so the two cannot differ."""
    if cls in _SHOWN:
        return cls
    _SHOWN.add(cls)
    hints = typing.get_type_hints(cls, include_extras=True)
    for field in dataclasses.fields(cls):
        hint = hints[field.name]
        inner = typing.get_args(hint)[0] if typing.get_origin(hint) is typing.Annotated else hint
        if dataclasses.is_dataclass(inner):
            show_bounds(inner)
            continue
        limit = COUNT_LIMITS.get(field.name)
        if limit is None:
            continue
        owner = next(c for c in cls.__mro__ if field.name in getattr(c, "__annotations__", {}))
        hint_text = functools.partial(_bound_hint, limit.most)
        owner.__annotations__[field.name] = typing.Annotated[hint, tyro.conf.arg(help_behavior_hint=hint_text)]
    return cls


_SHOWN: set[type] = set()


def _bound_hint(most: int, default: str) -> str:
    return f"(default: {default}; at most {most})"


def _refuse_empty_paths(argv: list[str]) -> None:
    """Refuse an empty path value (``--out ""``, ``--out=``: an unset shell variable, most likely), which would
    otherwise mean the current folder."""
    flags = {flag(name) for name in PATH_RULES} | {"--video"}
    pairs = [(a, b) for a, b in zip(argv, [*argv[1:], None], strict=True) if a in flags]
    pairs += [tuple(a.split("=", 1)) for a in argv if "=" in a and a.split("=", 1)[0] in flags]
    for name, value in pairs:
        if value is not None and not value.strip():
            raise ConfigError(f"{name} is empty (an unset shell variable?); give a path")


def _prepare(config) -> None:
    """Check the config before any work: the shared field rules (`narrated.errors.check_fields`), its own
    `validate()`, then its files and folders (`narrated.errors.check_paths`, its own `check_paths()`)."""
    try:
        os.getcwd()
    except FileNotFoundError:  # every relative path would read as "No such file"
        raise PathError("the working folder no longer exists (deleted or moved while the shell was in it); cd into "
                        "an existing folder and run the command again") from None
    check_fields(config)
    if callable(getattr(config, "validate", None)):
        config.validate()
    check_paths(config)
    if callable(getattr(config, "check_paths", None)):
        config.check_paths()


def output_folder_of(config) -> tuple[Path | None, str]:
    """The local folder a command's run writes (its ``--out`` or ``--output``; train-policy's run folder
    ``--output/--name``) and the flag that names it; (None, "") for a command without one or a store URL."""
    for name in ("out", "output"):
        value = getattr(config, name, None)
        if isinstance(value, (str, os.PathLike)) and not is_remote(value):
            folder = local_folder(value)
            if callable(getattr(config, "run_name", None)):  # several runs share --output, one folder each
                folder = folder / config.run_name()
            return folder, flag(name)
    return None, ""


def _output_locked(config, command: str) -> contextlib.AbstractContextManager:
    """The output folder's lock (`narrated.folders.output_lock`): a second run into it is refused at once."""
    folder, flag_name = output_folder_of(config)
    return contextlib.nullcontext() if folder is None else output_lock(folder, command, flag_name)


def _usage_message(box: str, command: str | None) -> str:
    """The message of tyro's usage error (a rich box, or plain text where stderr is not a terminal), on one
    line, with a pointer to --help. The box's title ("Value error") is left out."""
    parts, current = [], []
    for raw in box.splitlines():
        text = raw.strip().strip("│|").strip()
        if not text or set(text) <= set("─━-+╭╮╰╯ ") or text.startswith(("╭", "╰", "+-")):
            if current:
                parts.append(" ".join(current))
            current = []
            continue
        current.append(text)
    if current:
        parts.append(" ".join(current))
    if len(parts) > 1 and re.fullmatch(r"[A-Z][a-z]+( [a-z]+){0,3}", parts[0]):  # the title, as plain text
        parts = parts[1:]
    message = parts[0] if parts else "invalid command line"
    message = message.replace("Unrecognized options:", "unrecognised option(s):")
    message = _CHOICE.sub(_choice_message, message)
    where = f"narrated {command} --help" if command else "narrated --help"
    if command is None and argv_hint(message):
        message = f"{message}; commands are {', '.join(COMMANDS)}"
    return f"{message}; see {where}"


# tyro's refusal of a `Literal` option's value, said as `narrated.errors.one_of` says it.
_CHOICE = re.compile(r"invalid choice '(?P<value>[^']*)' for argument '(?P<flag>--[\w.-]+)'\.\s*"
                     r"Expected one of \((?P<choices>[^)]*)\)\s*\.")


def _choice_message(match: re.Match) -> str:
    choices = ", ".join(re.findall(r"'([^']*)'", match["choices"]))
    return f"{match['flag']} must be one of {choices}; got {match['value']!r}"


def argv_hint(message: str) -> bool:
    """Whether a usage message is about the command name (so the list of commands helps)."""
    return "unrecognised" in message or "subcommand" in message.lower()


def describe(error: BaseException) -> tuple[int | None, str]:
    """(exit code, one-line message) of an error the user can act on; (None, "") for a bug."""
    if isinstance(error, NarratedError):
        return error.exit_code, _one_line(str(error))
    if isinstance(error, OSError) and error.errno in _OS_HINTS:
        names = " -> ".join(str(n) for n in (error.filename, error.filename2) if n is not None)
        where = f"{names}: " if names else ""
        return 1, _one_line(f"{where}{error.strerror or error}; {_OS_HINTS[error.errno]}")
    if isinstance(error, MemoryError) or "DefaultCPUAllocator: can't allocate memory" in str(error):
        return 1, "out of memory; use smaller settings (fewer videos, images or a smaller batch) or free memory"
    wrapped = _WRAPPED_OS_ERROR.search(str(error)) if type(error).__name__ == "SafetensorError" else None
    if wrapped and int(wrapped["errno"]) in _OS_HINTS:  # safetensors reports a failed write as "(os error 27)"
        number = int(wrapped["errno"])
        return 1, _one_line(f"{os.strerror(number)} while writing a checkpoint; {_OS_HINTS[number]}")
    return None, ""


_WRAPPED_OS_ERROR = re.compile(r"\(os error (?P<errno>\d+)\)")


_OS_HINTS = {
    errno.ENOSPC: "the disk is full: free some space (or choose another output folder) and run again; "
                  "finished parts are kept",
    errno.EDQUOT: "the disk quota is used up: free some space and run again",
    errno.EROFS: "the file system is read-only: choose an output folder on a writable disk",
    errno.EACCES: "permission denied: choose a path you can read and write",
    errno.EPERM: "operation not permitted: choose a path you own",
    errno.ENOTDIR: "a part of that path is a file, not a folder: check the path",
    errno.EISDIR: "that is a folder where a file was expected: check the path",
    errno.ENOENT: "no such file or folder: check the path",
    errno.EEXIST: "it already exists: choose another path or remove it",
    errno.ENAMETOOLONG: "the name is too long: choose a shorter path",
    errno.EMFILE: "too many open files: raise the limit (ulimit -n) or use fewer workers",
    errno.EFBIG: "the file is larger than this system allows (ulimit -f): raise the limit or choose another disk",
    errno.ELOOP: "a symbolic link on that path loops: fix or remove the link",
}


def _quiet_stdout() -> None:
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a real file (tests): nothing to silence
        pass


def _one_line(message: str) -> str:
    return " ".join(message.split()) or "unknown error"


def _line(command: str | None, message: str) -> str:
    return f"narrated {command}: error: {message}" if command else f"narrated: error: {message}"


def _fail(command: str | None, message: str, code: int, debug: bool) -> None:
    if debug:
        _print_traceback()
    print(mask_secrets(_line(command, message)), file=sys.stderr)
    raise SystemExit(code) from None


def _print_names_as_given() -> None:
    """Print a path that is not UTF-8 (its bytes reach Python as surrogates, ``d\udcff``) as the bytes it was given,
    instead of failing with UnicodeEncodeError in a summary or an error line."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError, io.UnsupportedOperation):
            stream.reconfigure(errors="surrogateescape")


def _print_traceback() -> None:
    """The traceback being handled, on stderr, its secrets masked (a store's URL, its options' values)."""
    sys.stderr.write(mask_secrets(traceback.format_exc()))


def _exit_from(error: SystemExit, command: str | None) -> SystemExit:
    """A SystemExit raised by a command: a message (``SystemExit("error: ...")``) is printed as one line."""
    if not isinstance(error.code, str):
        return error
    message = error.code
    if message.startswith("narrated"):
        print(mask_secrets(_one_line(message)), file=sys.stderr)
        return SystemExit(2 if ": error: " in message else 1)
    message = message.removeprefix("error: ")
    print(mask_secrets(_line(command, _one_line(message))), file=sys.stderr)
    return SystemExit(2)


if __name__ == "__main__":
    main()
