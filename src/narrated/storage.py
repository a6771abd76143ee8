"""Output folders that a cluster can hold: local paths, ``file://`` URLs and object stores (``s3://``, ...).

A local path or ``file://`` URL is an ordinary folder (`local_folder`). Anything else is opened with fsspec
as a `Store`; its writes are atomic in the store's way: the bytes go to a hidden temporary key beside the
final one (``.<name>.tmp-<random>``), which is then moved onto the final key, so a reader (or a resumed run)
never sees a half-written file, and the temporary keys a killed task left behind are removed
(`Store.remove_stale`) before a run starts.

How to reach the store (credentials, endpoint) is fsspec's business: ``--storage-options`` takes the
filesystem's keyword arguments as JSON, e.g. for an S3-compatible server (MinIO, Ceph, moto)
``'{"client_kwargs": {"endpoint_url": "http://127.0.0.1:9000"}}'``; boto's environment variables
(``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_ENDPOINT_URL``) work as well.
"""

from __future__ import annotations

import errno
import json
import os
import posixpath
import uuid
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from narrated.errors import ConfigError, NarratedError, PathError, mask_secrets, remember_secrets, remember_url


def is_remote(location: str | os.PathLike) -> bool:
    """Whether `location` is a URL of a store other than the local file system."""
    text = str(location)
    return "://" in text and not text.startswith("file://")


def local_folder(location: str | os.PathLike) -> Path:
    """The local folder that a path or ``file://`` URL names."""
    text = str(location)
    return Path(text[len("file://"):]) if text.startswith("file://") else Path(location)


def parse_options(text: str | None) -> dict[str, Any]:
    """The ``--storage-options`` JSON object as a dict (empty for None)."""
    if not text:
        return {}
    try:
        options = json.loads(text)
    except json.JSONDecodeError as error:
        raise ConfigError(f"--storage-options is not JSON ({error.msg}); give an object such as "
                          "'{\"client_kwargs\": {\"endpoint_url\": \"http://127.0.0.1:9000\"}}'") from None
    if not isinstance(options, dict):
        raise ConfigError("--storage-options must be a JSON object ({...}) of the filesystem's keyword arguments")
    remember_secrets(options)  # masked in every line from here on (narrated.errors.mask_secrets)
    return options


class StoreError(NarratedError):
    """The store stopped answering, or refused, in the middle of a run (a dead endpoint, a server that died): the
    machine's fault, not the input's, so exit 1 as for a full disk; what was uploaded is kept."""

    exit_code = 1


#: Local OS errors that pass through a store operation as they are (the local disk's, said as such by the CLI).
_LOCAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EMFILE)


class Store:
    """A folder in an fsspec filesystem, addressed by paths relative to it (``"meta/info.json"``).

    Args:
        url: the folder, e.g. ``s3://bucket/datasets/nvd``.
        options: keyword arguments of the filesystem (`parse_options`).
    """

    def __init__(self, url: str, options: dict[str, Any] | None = None) -> None:
        try:
            import fsspec
        except ImportError:
            raise ConfigError(f"{url}: object-store outputs need fsspec; pip install -e '.[ray]'") from None
        remember_url(url)
        remember_secrets(options or {})
        try:
            self.fs, root = fsspec.core.url_to_fs(url, **(options or {}))
        except (ImportError, ValueError) as error:
            raise ConfigError(mask_secrets(f"{url}: cannot open this store ({error}); install its fsspec package "
                                           "(s3fs for s3://, gcsfs for gs://) or fix the URL")) from None
        except TypeError as error:  # an option this filesystem does not take
            raise ConfigError(mask_secrets(f"{url}: the store does not take these --storage-options ({error}); see "
                                           "its fsspec filesystem's keyword arguments")) from None
        except Exception as error:  # noqa: BLE001  (stores that connect on open: ftp, sftp, webdav)
            detail = " ".join(str(error).split())[:300] or type(error).__name__
            raise PathError(mask_secrets(f"{url}: cannot reach the store ({type(error).__name__}: {detail}); check the "
                                         "URL, that the server is up, the credentials and --storage-options")) from None
        self.url = url
        self.root = root.rstrip("/")

    @contextmanager
    def _talking(self, doing: str) -> Iterator[None]:
        """Within this block a failure of the store (connection refused or lost, a timeout, a server error, access
        denied) is a `StoreError` naming the URL (its credentials masked) and what was being done."""
        try:
            yield
        except (NarratedError, FileNotFoundError):
            raise
        except OSError as error:
            if error.errno in _LOCAL_ERRNOS:
                raise
            raise self._failed(doing, error) from None
        except Exception as error:  # noqa: BLE001  (botocore, aiohttp, gcsfs: each store its own exception types)
            raise self._failed(doing, error) from None

    def _failed(self, doing: str, error: BaseException) -> StoreError:
        detail = " ".join(str(error).split())[:300] or type(error).__name__
        return StoreError(mask_secrets(f"{self.url}: the store failed while {doing} ({type(error).__name__}: {detail})"
                                       "; check that it is up and reachable (endpoint, network, credentials), then run "
                                       "the command again: what was written is kept"))

    def path(self, rel: str) -> str:
        """The store path of `rel`."""
        return posixpath.join(self.root, rel)

    def files(self) -> set[str]:
        """Every file below the folder, as paths relative to it (empty if the folder is not there)."""
        return set(self.listing())

    def listing(self, fresh: bool = False) -> dict[str, dict[str, Any]]:
        """Every file below the folder with its fsspec details (size, ETag or modification time), by path
        relative to the folder; empty if the folder is not there. `fresh`: ask the store, not fsspec's cache
        of earlier listings (to see changes that another process made)."""
        if fresh:
            self.fs.invalidate_cache(self.root)
        try:
            found = self.fs.find(self.root, detail=True)
        except FileNotFoundError:
            return {}
        except Exception as error:  # noqa: BLE001  (the first contact: credentials, endpoint, bucket)
            detail = " ".join(str(error).split())[:300]
            raise PathError(mask_secrets(f"{self.url}: cannot list the store ({type(error).__name__}: {detail}); check "
                                         "the URL, the credentials and --storage-options (e.g. the endpoint_url)")
                            ) from None
        prefix = self.root + "/"
        return {p[len(prefix):]: info for p, info in found.items()
                if p.startswith(prefix) and info.get("type", "file") != "directory"}

    def read_text(self, rel: str) -> str | None:
        """The text of `rel`, or None if there is no such file."""
        try:
            with self._talking(f"reading {rel}"), self.fs.open(self.path(rel), "rb") as handle:
                return handle.read().decode("utf-8")
        except FileNotFoundError:
            return None

    def put(self, local: str | os.PathLike, rel: str) -> None:
        """Upload the local file `local` to `rel`, atomically (temporary key, then moved onto `rel`)."""
        final = self.path(rel)
        parent, name = posixpath.split(final)
        tmp = posixpath.join(parent, f".{name}.tmp-{uuid.uuid4().hex}")
        with self._talking(f"uploading {rel}"):
            try:
                self.fs.put_file(str(local), tmp)
                self.fs.mv(tmp, final)
            except BaseException:
                with suppress(Exception):  # a dead store: the next run's `remove_stale` removes the key
                    if self.fs.exists(tmp):
                        self.fs.rm(tmp)
                raise

    def get(self, rel: str, local: str | os.PathLike) -> None:
        """Download `rel` to the local file `local` (its folder is created)."""
        Path(local).parent.mkdir(parents=True, exist_ok=True)
        with self._talking(f"downloading {rel}"):
            self.fs.get_file(self.path(rel), str(local))

    def remove(self, rel: str) -> None:
        """Delete the file or folder `rel`, if it is there."""
        path = self.path(rel)
        with self._talking(f"removing {rel}"):
            if self.fs.exists(path):
                self.fs.rm(path, recursive=True)

    def remove_stale(self, files: set[str] | None = None) -> int:
        """Delete the temporary keys that killed writes left behind; returns how many."""
        stale = [rel for rel in (self.files() if files is None else files)
                 if posixpath.basename(rel).startswith(".") and ".tmp" in posixpath.basename(rel)]
        for rel in stale:
            with self._talking(f"removing the stale key {rel}"):
                self.fs.rm(self.path(rel))
        return len(stale)


def open_store(location: str | os.PathLike, options: dict[str, Any] | str | None = None) -> Store:
    """The `Store` at a remote `location`; raises `PathError` for a local one (use `local_folder`)."""
    if not is_remote(location):
        raise PathError(f"{location} is a local folder, not a store URL")
    return Store(str(location), parse_options(options) if isinstance(options, str) or options is None else options)


# The datasets and checkpoints a command reads and writes through a store: `narrated.staging`.
