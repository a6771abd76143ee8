"""Store folders as local folders: the datasets and checkpoints a command reads, and the ones it writes.

`fetch` mirrors a store folder (`narrated.storage.Store`) into a local cache and returns the local copy
(a local path is returned as it is); `staged` gives a command a local folder to write into and uploads it
(`publish`, atomic per file, the completing record last) when the command succeeds. The cache is
``$NARRATED_CACHE`` (`cache_root`); docs/scaling.md has the details and the guarantees.
"""

from __future__ import annotations

import json
import os
import posixpath
import uuid
from pathlib import Path
from typing import Any

from narrated.errors import ConfigError, PathError, mask_secrets, output_url
from narrated.storage import Store, is_remote, local_folder, parse_options

#: Environment variable with the fsspec options (JSON) of store URLs given to commands without
#: ``--storage-options`` (all but `narrated generate`); boto's own variables work as well.
OPTIONS_ENV = "NARRATED_STORAGE_OPTIONS"
#: Environment variable naming the local cache of `fetch` and `staged` (default ``~/.cache/narrated``).
CACHE_ENV = "NARRATED_CACHE"


def cache_root() -> Path:
    """The local folder holding copies of store folders: ``$NARRATED_CACHE``, else ``$XDG_CACHE_HOME/narrated``,
    else ``~/.cache/narrated``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "narrated"


def _options(options: dict[str, Any] | str | None) -> dict[str, Any]:
    """The filesystem options given (a dict or JSON), or else those of ``$NARRATED_STORAGE_OPTIONS``."""
    if options is not None:
        return parse_options(options) if isinstance(options, str) else options
    try:
        return parse_options(os.environ.get(OPTIONS_ENV))
    except ConfigError as error:  # name the variable the user set, not a flag they did not give
        raise ConfigError(str(error).replace("--storage-options", f"${OPTIONS_ENV}", 1)) from None


def _key(url: str) -> str:
    import hashlib

    return hashlib.sha256(url.rstrip("/").encode()).hexdigest()[:20]


def _is_temporary(rel: str) -> bool:
    """A hidden name anywhere in `rel` (``.x.tmp-...`` keys of killed uploads, ``.commit``, ``.resume.old``)."""
    return any(part.startswith(".") for part in rel.split("/"))


def _version(info: dict[str, Any]) -> str:
    """What identifies a file's content in a listing: its size and the store's ETag/checksum/modification time."""
    for key in ("ETag", "etag", "md5Hash", "md5", "crc32c", "checksum", "LastModified", "last_modified", "mtime",
                "updated", "created"):
        if info.get(key) is not None:
            return f"{info.get('size')}:{info[key]}"
    return str(info.get("size"))


def _plain_md5(info: dict[str, Any]) -> str | None:
    """The MD5 of a file's bytes where its listing gives one (an S3 ETag of a single-part upload)."""
    import re

    tag = str(info.get("ETag") or info.get("etag") or "").strip('"')
    return tag if re.fullmatch(r"[0-9a-f]{32}", tag) else None


def _digest(listing: dict[str, dict[str, Any]]) -> str:
    import hashlib

    text = json.dumps({rel: _version(info) for rel, info in sorted(listing.items())}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def process_alive(pid: int) -> bool:
    """Whether process `pid` exists on this host (a zombie counts, as does one of another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _host() -> str:
    import socket

    return socket.gethostname()


def _remove_stale_partials(parent: Path) -> None:
    """Delete the ``.partial-<pid>-<random>-<host>`` download folders under `parent` whose process, on this
    host, is gone (killed); those of other hosts (a cache on a shared disk) are left to them."""
    import shutil

    for partial in parent.glob(".partial-*"):
        parts = partial.name.split("-", 3)
        if len(parts) == 4 and parts[3] != _host():
            continue
        if len(parts) < 3 or not parts[1].isdigit() or not process_alive(int(parts[1])):
            shutil.rmtree(partial, ignore_errors=True)


def _download(store: Store, listing: dict[str, dict[str, Any]], parent: Path) -> Path:
    """Download the files of `listing` into a new ``parent/.partial-<pid>-<random>-<host>`` folder, each checked
    against its listing (size; MD5 where the store gives one); returns that folder."""
    import hashlib
    import shutil

    parent.mkdir(parents=True, exist_ok=True)
    partial = parent / f".partial-{os.getpid()}-{uuid.uuid4().hex[:8]}-{_host()}"
    partial.mkdir()
    try:
        for rel, info in sorted(listing.items()):
            local = partial / rel
            if not local.resolve().is_relative_to(partial.resolve()):
                raise PathError(mask_secrets(f"{store.url}: the key {rel!r} leads outside the folder; refusing to "
                                             "copy it"))
            store.get(rel, local)
            size, md5 = info.get("size"), _plain_md5(info)
            if (size is not None and local.stat().st_size != size) or (
                    md5 is not None and hashlib.md5(local.read_bytes()).hexdigest() != md5):
                raise PathError(mask_secrets(f"{store.url}/{rel} changed while it was being copied (size or checksum "
                                             "differs from the listing); run the command again"))
    except BaseException:  # a failed copy leaves nothing (a killed one: `_remove_stale_partials`)
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return partial


def fetch(location: str | os.PathLike | None, options: dict[str, Any] | str | None = None,
          what: str = "--data") -> Path | None:
    """The local folder of a dataset or checkpoint: a local path (or ``file://`` URL) as it is; a store URL
    copied into the local cache (`cache_root`) first.

    The copy is content-checked: the store's listing (every file's size and ETag or modification time) names
    the copy (``<cache>/stores/<url key>/<listing digest>``), so it is downloaded again exactly when the
    store's files changed, and used as it is otherwise. A download goes into a ``.partial-<pid>-*`` folder
    that is renamed into place only when every file arrived and matched the listing: a killed download never
    leaves a folder that looks complete (its partial folder is removed by the next `fetch`). Older copies of
    the same URL are removed once a newer one is in place. Hidden keys (a killed upload's temporary keys)
    are not copied.

    Args:
        location: the folder; None is passed through (an optional input left out).
        options: the filesystem's keyword arguments (a dict or JSON); None: ``$NARRATED_STORAGE_OPTIONS``.
        what: the flag that named it, for error messages.

    Raises:
        PathError: the store cannot be reached, holds nothing at `location`, or changed during the copy.
    """
    import shutil

    if location is None:
        return None
    if not is_remote(location):
        return local_folder(location)
    url = str(location).rstrip("/")
    store = Store(url, _options(options))
    listing = {rel: info for rel, info in store.listing(fresh=True).items() if not _is_temporary(rel)}
    if not listing:
        raise PathError(mask_secrets(f"{what} {url}: the store holds nothing there; check the URL (bucket and folder) "
                                     "or write it first (e.g. `narrated generate --out URL`)"))
    parent = cache_root() / "stores" / _key(url)
    final = parent / _digest(listing)
    if final.is_dir():
        return final
    _remove_stale_partials(parent)
    partial = _download(store, listing, parent)
    try:
        os.rename(partial, final)  # atomic; another process may have placed the same copy first
    except OSError:
        shutil.rmtree(partial, ignore_errors=True)
        if not final.is_dir():
            raise
    for older in parent.iterdir():
        if older != final and not older.name.startswith("."):
            shutil.rmtree(older, ignore_errors=True)
    return final


def publish(local: str | os.PathLike, location: str, options: dict[str, Any] | str | None = None,
            last: tuple[str, ...] = ("config.json",)) -> int:
    """Upload the local folder `local` to the store folder `location`, mirroring it; returns the files uploaded.

    Each file goes up atomically (`Store.put`); a file named in `last` (a checkpoint's record, which says
    the folder is complete) is removed from the store first and uploaded after every other file, so a
    killed upload leaves a folder without it (refused as incomplete), never one that looks complete with
    another version's files. Files the store holds that `local` no longer has are then deleted. Hidden
    files and folders (temporary files, resume state such as ``.resume.old``) are not uploaded.
    """
    store = Store(str(location).rstrip("/"), _options(options))
    root = Path(local)
    files = sorted(str(p.relative_to(root)) for p in root.rglob("*")
                   if p.is_file() and not _is_temporary(str(p.relative_to(root))))
    before = store.listing(fresh=True)
    for rel in last:
        if rel in before:
            store.remove(rel)
    for rel in sorted(files, key=lambda r: (r in last, r)):
        store.put(root / rel, rel)
    for rel in sorted(set(before) - set(files)):
        store.remove(rel)
    return len(files)


class Staged:
    """Where a command writes an output folder named by a store URL: see `staged`."""

    def __init__(self, location: str, options: dict[str, Any] | str | None = None, what: str = "--out") -> None:
        self.url = str(location).rstrip("/")
        output_url(what.removeprefix("--").replace("-", "_"), self.url)
        self.options = _options(options)
        self.what = what
        # <cache>/outputs/<url key>/<the URL's last part>: the folder has the name the URL gives it.
        self.folder = cache_root() / "outputs" / _key(self.url) / (posixpath.basename(self.url) or "root")
        self._record = self.folder.parent / ".synced.json"

    def prepare(self) -> Path:
        """The local folder, holding the store's current files (or, if the store has not changed since the
        last upload from here, the local folder as a killed run left it, so that ``--resume`` resumes)."""
        import shutil

        store = Store(self.url, self.options)
        listing = {rel: info for rel, info in store.listing(fresh=True).items() if not _is_temporary(rel)}
        digest = _digest(listing)
        try:
            synced = json.loads(self._record.read_text())["store"]
        except (OSError, ValueError, KeyError, TypeError):
            synced = None
        if synced == digest and self.folder.is_dir():
            return self.folder
        parent = self.folder.parent
        _remove_stale_partials(parent)
        partial = _download(store, listing, parent)
        if self.folder.exists():
            shutil.rmtree(self.folder)
        os.rename(partial, self.folder)
        self._write_record(digest)
        return self.folder

    def finish(self, last: tuple[str, ...] = ("config.json",)) -> int:
        """Upload the local folder to the store (`publish`) and note what the store now holds; returns the
        number of files uploaded."""
        count = publish(self.folder, self.url, self.options, last)
        store = Store(self.url, self.options)
        self._write_record(_digest({rel: info for rel, info in store.listing(fresh=True).items()
                                    if not _is_temporary(rel)}))
        return count

    def _write_record(self, digest: str) -> None:
        tmp = self._record.with_name(f".{self._record.name}.tmp-{uuid.uuid4().hex[:8]}")
        tmp.write_text(json.dumps({"url": self.url, "store": digest}))
        os.replace(tmp, self._record)


def staged(location: str | os.PathLike, options: dict[str, Any] | str | None = None, what: str = "--out",
           last: tuple[str, ...] = ("config.json",)):
    """A context manager giving the local folder a command writes its output folder (a checkpoint) into.

    A local path (or ``file://`` URL) is that folder itself, and nothing else happens. For a store URL the
    folder is ``<cache>/outputs/<url key>/<last part of the URL>``, filled with what the store holds (so
    ``--resume`` continues a run another machine uploaded); when the block ends without an exception it is
    uploaded with `publish` (atomic per file, the record named in `last` last; one line says so). A run
    that fails or is killed uploads nothing and leaves the local folder as it was, so that running it again
    with ``--resume`` continues it.
    """
    import contextlib

    @contextlib.contextmanager
    def manage():
        if not is_remote(location):
            yield local_folder(location)
            return
        stage = Staged(str(location), options, what)
        yield stage.prepare()
        print(mask_secrets(f"{stage.url}: uploaded {stage.finish(last)} files (written in {stage.folder})"))

    return manage()
