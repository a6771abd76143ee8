"""Where independent units of work run: local processes (the default) or Ray tasks.

Every command that fans out (`narrated generate`: one video per unit; `narrated benchmark rewards`: one
seed; `narrated benchmark policies`: one policy run) hands its units to an `Executor`:

- `LocalExecutor` is the process pool the commands always used (spawned processes, one physics client
  each); with one worker (and no `maxtasksperchild`) it runs the units in this process.
- `RayExecutor` makes each unit one Ray task with its resources declared (`Resources`: CPUs, GPUs; a
  unit asking for more GPUs than the cluster has is refused up front rather than left pending forever) and
  Ray's task retries, so a worker killed mid-unit is run again. ``address=None`` starts a local Ray on
  demand (``workers`` CPUs, no dashboard) and shuts it down afterwards; ``"auto"`` joins the cluster
  this machine is part of; ``"ray://host:10001"`` connects through Ray Client.

A unit must be a module-level function of one picklable argument whose result depends on that argument
alone (seeded), so that where it runs never changes what it returns; `Executor.map` yields
``(index, result)`` pairs as units finish, and callers put them back in order.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, get_args

from narrated.errors import ConfigError, NarratedError

#: Where work runs: a local process pool, or Ray tasks.
ExecutorKind = Literal["local", "ray"]

#: The executors `--executor` names.
EXECUTORS: tuple[str, ...] = get_args(ExecutorKind)


@dataclass(frozen=True)
class Resources:
    """What one unit of work needs from the node that runs it.

    Attributes:
        cpus: CPUs (Ray's ``num_cpus``).
        gpus: GPUs (Ray's ``num_gpus``; a fraction such as 0.5 lets two units share one). Only Ray places
            units by GPUs: the local executor refuses ``gpus > 0`` (`check_gpus`). Ray makes the GPUs it gives
            a unit its only visible ones (``CUDA_VISIBLE_DEVICES``); the unit itself must use them.
    """

    cpus: float = 1.0
    gpus: float = 0.0

    def __post_init__(self) -> None:
        for name, value in (("cpus", self.cpus), ("gpus", self.gpus)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"Resources({name}={value!r}): {name} per unit must be a finite number >= 0")
        if self.cpus == 0 and self.gpus == 0:
            raise ConfigError("Resources(cpus=0, gpus=0): a unit of work needs at least some CPU or GPU")


class Executor(Protocol):
    """Runs units of work; a context manager (its resources are released on exit)."""

    workers: int

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any],
            resources: Resources | None = None) -> Iterator[tuple[int, Any]]:
        """Run ``fn(item)`` for each item; yield ``(index of the item, result)`` as each finishes."""
        ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...


class LocalExecutor:
    """Today's process pool: `workers` spawned processes (or this process, for one worker).

    Args:
        workers: processes; 1 runs the units here, one after another (unless `maxtasksperchild` is set).
        maxtasksperchild: units a process runs before it is replaced (None: no limit); 1 gives every
            unit a fresh interpreter (its own peak RSS), as the policy benchmarks need, even with one worker.
    """

    def __init__(self, workers: int = 1, maxtasksperchild: int | None = None) -> None:
        self.workers = max(1, int(workers))
        self.maxtasksperchild = maxtasksperchild

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any],
            resources: Resources | None = None) -> Iterator[tuple[int, Any]]:
        """See `Executor.map`; `resources` is not needed here (the pool size is the limit), but GPUs are
        refused: the local pool does not place units by GPUs (`check_gpus`)."""
        if resources is not None:
            check_gpus("local", resources.gpus)
        items = list(items)
        if self.maxtasksperchild is None and (self.workers == 1 or len(items) <= 1):
            for index, item in enumerate(items):
                yield index, fn(item)
            return
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with context.Pool(min(self.workers, len(items)), maxtasksperchild=self.maxtasksperchild) as pool:
            yield from pool.imap_unordered(_Indexed(fn), list(enumerate(items)))


class _Indexed:
    """``fn`` applied to the item of an ``(index, item)`` pair, the index passed through (picklable)."""

    def __init__(self, fn: Callable[[Any], Any]) -> None:
        self.fn = fn

    def __call__(self, pair: tuple[int, Any]) -> tuple[int, Any]:
        index, item = pair
        return index, self.fn(item)


class RayExecutor:
    """Each unit one Ray task, at most `workers` in flight, each retried up to `max_retries` times.

    Args:
        address: None starts a local Ray (`workers` CPUs) for the lifetime of this executor, unless Ray is
            already initialised in this process; ``"auto"`` or ``"ray://host:10001"`` connects to a cluster.
        workers: units in flight at once (the cluster's free CPUs decide how many really run).
        max_retries: re-runs of a unit whose worker process died (Ray's task retries).
    """

    def __init__(self, address: str | None = None, workers: int = 1, max_retries: int = 3) -> None:
        self.address = address or None
        self.workers = max(1, int(workers))
        self.max_retries = max_retries
        self._owns = False

    def __enter__(self) -> RayExecutor:
        ray = _import_ray()
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False, "ignore_reinit_error": True}
            if self.address is None:
                kwargs.update(num_cpus=self.workers, include_dashboard=False, _node_ip_address="127.0.0.1")
            if self.address not in (None, "auto", "local"):
                _check_reachable(self.address)
            try:
                ray.init(address=self.address or "local", **kwargs)  # "local": never join a stray cluster
            except (ConnectionError, TimeoutError) as error:
                raise ConfigError(f"--ray-address {self.address}: no Ray cluster answered ({error}); start one "
                                  "with `ray start --head`, or leave --ray-address out for a local Ray") from None
            except (ValueError, RuntimeError) as error:  # an address Ray cannot use, a version mismatch, ...
                detail = " ".join(str(error).split())[:300]
                raise ConfigError(f"--ray-address {self.address}: Ray cannot connect there ({detail}); give auto, "
                                  "HOST:PORT of the head node or ray://HOST:10001") from None
            self._owns = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._owns:
            _import_ray().shutdown()
            self._owns = False

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any],
            resources: Resources | None = None) -> Iterator[tuple[int, Any]]:
        """See `Executor.map`: one task per item with `resources` (default one CPU) declared."""
        ray = _import_ray()
        resources = resources or Resources()
        if resources.gpus > 0:
            have = float(ray.cluster_resources().get("GPU", 0))
            if have < resources.gpus:
                raise ConfigError(f"--gpus-per-run {resources.gpus:g}: the Ray cluster has {have:g} GPUs, so no "
                                  "run could ever start; connect to a cluster with GPU nodes (--ray-address) or "
                                  "drop --gpus-per-run")
        task = ray.remote(fn).options(num_cpus=resources.cpus, num_gpus=resources.gpus,
                                      max_retries=self.max_retries, retry_exceptions=False)
        items = list(items)
        pending: dict[Any, int] = {}
        queue = iter(enumerate(items))
        for index, item in queue:
            pending[task.remote(item)] = index
            if len(pending) >= self.workers:
                break
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            index = pending.pop(ref)
            yield index, _result(ray, ref)
            for next_index, item in queue:
                pending[task.remote(item)] = next_index
                break


def _result(ray, ref):
    """``ray.get(ref)``, a user-facing error of the task (a `NarratedError` such as a dying store's, an `OSError` such
    as a full disk) raised as itself rather than as Ray's wrapper, whose message holds the remote traceback."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as error:
        cause = getattr(error, "cause", None)
        if isinstance(cause, (NarratedError, OSError)):
            raise cause from None
        raise


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray, which is not installed; install the extra: "
                          "pip install -e '.[ray]'") from None
    return ray


def make_executor(executor: ExecutorKind = "local", workers: int = 1, ray_address: str | None = None,
                  maxtasksperchild: int | None = None) -> Executor:
    """The executor `--executor` names (`EXECUTORS`), sized by `--workers`, Ray's at `--ray-address`."""
    check_executor(executor, ray_address)
    if executor == "local":
        return LocalExecutor(workers, maxtasksperchild=maxtasksperchild)
    address = ray_address or os.environ.get(RAY_ADDRESS_ENV) or None
    if not ray_address and address:
        check_ray_address(address, f"${RAY_ADDRESS_ENV}")
    return RayExecutor(address, workers)


#: Environment variable giving the Ray address of commands run without --ray-address.
RAY_ADDRESS_ENV = "NARRATED_RAY_ADDRESS"
_HOST = r"(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,252}[A-Za-z0-9])?)"
_RAY_ADDRESS = re.compile(rf"^(?:ray://)?(?P<host>{_HOST}):(?P<port>\d{{1,5}})$")


#: Seconds to wait for a Ray head node to accept a connection (Ray itself retries a dead address for minutes).
CONNECT_TIMEOUT_S = 10.0


def _check_reachable(address: str) -> None:
    """Raise `ConfigError` unless something accepts a TCP connection at `address` (``[ray://]HOST:PORT``) within
    `CONNECT_TIMEOUT_S`."""
    import socket

    host, port = address.removeprefix("ray://").rsplit(":", 1)
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as error:
        reason = "timed out" if isinstance(error, TimeoutError) else (error.strerror or str(error))
        raise ConfigError(f"--ray-address {address}: no Ray cluster answered ({reason}); start one with `ray start "
                          "--head` (or check the host and port), or leave --ray-address out for a local Ray") from None


def check_ray_address(address: str, what: str = "--ray-address") -> None:
    """Raise `ConfigError` unless `address` is one Ray's ``init`` takes: ``auto``, ``local``, ``HOST:PORT`` (the head
    node's GCS port, 6379 by default) or ``ray://HOST:PORT`` (Ray Client, 10001 by default), PORT in 1..65535."""
    if address in ("auto", "local"):
        return
    match = _RAY_ADDRESS.match(address)
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise ConfigError(f"{what} {address!r} is not a Ray address; give auto, HOST:PORT of the head node (e.g. "
                          "10.0.0.5:6379) or ray://HOST:10001 for Ray Client")


def check_executor(executor: str, ray_address: str | None, gpus_per_run: float = 0.0) -> None:
    """Raise `ConfigError` for an unknown `--executor`, a `--ray-address` without ``--executor ray``, or a
    `--gpus-per-run` the executor cannot give (`check_gpus`)."""
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor {executor!r} is not one of {', '.join(EXECUTORS)}; choose one of them")
    if ray_address and executor != "ray":
        raise ConfigError("--ray-address is given but --executor is local; add --executor ray or drop it")
    if ray_address:
        check_ray_address(ray_address)
    check_gpus(executor, gpus_per_run)


def check_gpus(executor: str, gpus_per_run: float) -> None:
    """Raise `ConfigError` unless `gpus_per_run` (``--gpus-per-run``) is a number >= 0 that `executor` can
    give: GPUs per unit are Ray's to place (``num_gpus``); the local pool runs every unit on this machine as
    it is, so it refuses them rather than ignore them."""
    if (isinstance(gpus_per_run, bool) or not isinstance(gpus_per_run, (int, float))
            or not math.isfinite(gpus_per_run) or gpus_per_run < 0):
        raise ConfigError(f"--gpus-per-run must be a number >= 0 (1: a GPU per run; 0.5: two runs share one), "
                          f"got {gpus_per_run!r}")
    if gpus_per_run > 0 and executor != "ray":
        raise ConfigError(f"--gpus-per-run {gpus_per_run:g} asks Ray to give each run a GPU, but --executor is "
                          "local, which places nothing by GPUs; add --executor ray (with --ray-address for a "
                          "cluster) or drop --gpus-per-run")
