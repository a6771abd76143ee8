"""Output folders: one run at a time (`output_lock`), and whole-folder outputs made atomically (check the target
folder, build beside it, rename it into place).

`output_lock` is taken by the CLI for every command's output folder. `staged_folder` is used by `narrated
ingest`, `narrated export --format lerobot`, `narrated record` and `narrated score-frames`: on any error
nothing half-written is left at the target, and an existing target is only replaced (with ``overwrite``) once
the new folder is complete.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from narrated.errors import PathError
from narrated.staging import process_alive


class OutputBusyError(PathError):
    """Another run is writing the same output folder."""


def lock_file(folder: str | os.PathLike) -> Path:
    """Where the lock of output folder `folder` lives: ``$XDG_RUNTIME_DIR/narrated-<uid>/locks/<hash of its
    resolved path>.lock`` (the system's temporary folder where that variable is unset).

    Outside the folder, its parent and the cache, so that taking the lock changes nothing the user sees (an
    output that must be new or empty stays so; a refused run leaves the tree as it was), and the same for
    every spelling of the path (relative, through a symbolic link). Per user and per machine: runs of two
    users, or on two hosts sharing a disk, do not see each other's locks.
    """
    key = hashlib.sha256(os.fsencode(Path(folder).resolve())).hexdigest()[:24]  # fsencode: any bytes a name holds
    runtime = Path(os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir())
    return runtime / f"narrated-{os.getuid()}" / "locks" / f"{key}.lock"


@contextmanager
def output_lock(folder: str | os.PathLike, command: str, flag_name: str = "--out") -> Iterator[None]:
    """Hold the advisory lock (``fcntl.flock``) of output folder `folder` for the block; refuse at once if another
    run holds it.

    The lock file records the holder (pid, host, command, folder, start time), for the refusal's message. The
    kernel drops a lock when its process dies, however it dies: the file a killed run left (a stale lock, its
    pid dead) is simply taken over. The file is removed at the end while still locked; a run that opened it in
    between finds it unlinked and tries again, so two runs never both hold a lock. Where no lock file can be
    created (a read-only temporary folder), the block runs unlocked.

    Raises:
        OutputBusyError: another live run (or a process it left behind) holds the lock.
    """
    path = lock_file(folder)
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd = _locked(path, folder, flag_name)
    except OSError as error:
        if error.errno not in (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT):
            raise
        yield
        return
    try:
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
                  "folder": str(Path(folder).resolve()), "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        yield
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)  # releases the lock


def _locked(path: Path, folder: str | os.PathLike, flag_name: str) -> int:
    """A descriptor of `path` holding its exclusive lock; `OutputBusyError` if another process holds it."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputBusyError(f"{flag_name} {folder} is being written by another run ({holder}); wait for it to "
                                  f"finish or stop it, or choose another {flag_name}") from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:  # the holder finished and removed it between our open and our lock
            same = False
        if same:
            return fd
        os.close(fd)


def _holder(fd: int) -> str:
    """The lock holder's description: ``narrated generate, pid 123 on host, since ...``."""
    try:
        record = json.loads(os.pread(fd, 4096, 0).decode())
        pid = int(record["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return "pid unknown: it is starting"
    where = f" on {record['host']}" if record.get("host") not in (None, socket.gethostname()) else ""
    text = f"narrated {record.get('command', '?')}, pid {pid}{where}, since {record.get('since', '?')}"
    if not where and not process_alive(pid):
        text += "; that process has ended but one it started still holds the lock: stop it"
    return text


#: The longest file name that ext4, XFS, Btrfs, APFS and NTFS allow (bytes).
NAME_MAX = 255


def hidden_name(name: str, label: str, room: int = 0) -> str:
    """``.<name>.<label>-``: the prefix of a hidden file or folder beside `name`, shortened (its head kept, a hash
    of the whole name added) so that it and `room` more bytes (a random suffix) fit in `NAME_MAX`: any name the
    user may give an output (up to 255 bytes) gets a staging folder beside it."""
    prefix = f".{name}.{label}-"
    if len(os.fsencode(prefix)) + room <= NAME_MAX:  # bytes on disk; a name need not be UTF-8
        return prefix
    digest = hashlib.sha256(os.fsencode(name)).hexdigest()[:12]
    keep = NAME_MAX - room - len(f"..~{digest}.{label}-".encode())
    head = os.fsencode(name)[:max(keep, 0)].decode(errors="ignore")
    return f".{head}~{digest}.{label}-"


def umask() -> int:
    """The process's umask (read from /proc where it can be, so that it is never changed, even briefly)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def created_mode(folder: bool = False) -> int:
    """The mode a new file (0666) or folder (0777) gets under the umask: what staging and temporary names, created
    0600 / 0700 by `tempfile`, are given before they take their final names."""
    return (0o777 if folder else 0o666) & ~umask()


def _holds_cwd(folder: Path) -> bool:
    """Whether `folder` is the working folder or one above it (renaming onto it would leave the shell in a
    deleted folder)."""
    try:
        cwd, target = Path.cwd().resolve(), folder.resolve()
    except OSError:  # the working folder was deleted
        return False
    return cwd == target or target in cwd.parents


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
    """Rename the finished folder `staging` onto `out` (checked again); a replaced `out` is deleted after.

    An `out` that is the working folder (``--out .``) or holds it keeps its own inode: its old entries are moved
    aside and the new ones moved in (``meta/`` last, so that a reader never sees a dataset before its files),
    since renaming onto it would leave the user's shell in a deleted folder.
    """
    check_out(out, overwrite, error)
    suffix = staging.name.rsplit("-", 1)[-1]
    old = out.with_name(hidden_name(out.name, "replaced", len(suffix)) + suffix)
    if out.is_dir() and _holds_cwd(out):
        _fill_in_place(staging, out, old)
        return
    if out.is_dir():
        out.rename(old)
    else:
        old = None
    staging.rename(out)
    if old is not None:
        shutil.rmtree(old)


def _fill_in_place(staging: Path, out: Path, old: Path) -> None:
    """Replace the entries of folder `out` by those of `staging` (see `move_into_place`)."""
    entries = list(out.iterdir())
    if entries:
        old.mkdir()
        for entry in entries:
            entry.rename(old / entry.name)
    for entry in sorted(staging.iterdir(), key=lambda e: e.name == "meta"):
        entry.rename(out / entry.name)
    staging.rmdir()
    if entries:
        shutil.rmtree(old)


@contextmanager
def staged_folder(out: Path, overwrite: bool, label: str, error: type[Exception] = PathError) -> Iterator[Path]:
    """Yield a fresh folder beside `out` (``.<name>.<label>-XXXX``, shortened where `out`'s name is long); move it
    onto `out` if the block succeeds.

    `out` is made absolute first (``--out .`` stages beside the working folder, not inside it), and a symbolic
    link is followed: the folder it leads to is replaced and the link kept. The staging folder gets the mode a
    new folder gets under the umask (not `tempfile`'s 0700). Whatever happens, it is gone afterwards.
    """
    out = Path(os.path.realpath(out)) if out.is_symlink() else Path(os.path.abspath(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=hidden_name(out.name, label, 8), dir=out.parent))
    try:
        os.chmod(staging, created_mode(folder=True))
        yield staging
        move_into_place(staging, out, overwrite, error)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
