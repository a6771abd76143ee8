"""Helpers of the scale-out tests (imported by name: pytest puts this folder on sys.path)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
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


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def two_node_cluster(port: int, cpus_per_node: int = 1, timeout: float = 180.0) -> Iterator[str]:
    """A Ray head and a second node (each ``ray start --block`` in its own process group, loopback only).

    Yields the address a driver passes as ``--ray-address``; on exit both process groups are ended by
    their ids (SIGTERM, then SIGKILL), which stops every Ray process they started.
    """
    ray_bin = str(Path(sys.executable).with_name("ray"))
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", str(cpus_per_node), "--block", "--disable-usage-stats"]
    address = f"127.0.0.1:{port}"
    nodes: list[subprocess.Popen] = []
    try:
        nodes.append(subprocess.Popen([ray_bin, "start", "--head", "--port", str(port), "--include-dashboard=false",
                                       *common], start_new_session=True, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        _wait_for_port(port, timeout, nodes[0])
        nodes.append(subprocess.Popen([ray_bin, "start", "--address", address, *common], start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address
    finally:
        for node in reversed(nodes):
            _end_group(node)


def _wait_for_port(port: int, timeout: float, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"ray start --head exited with {process.returncode}")
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"the Ray head did not listen on 127.0.0.1:{port} within {timeout:.0f} s")


def _end_group(process: subprocess.Popen) -> None:
    for sig, wait in ((signal.SIGTERM, 30), (signal.SIGKILL, 10)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    time.sleep(1)
    with contextlib.suppress(ProcessLookupError):  # children of the group that outlived its leader
        os.killpg(process.pid, signal.SIGKILL)


def wait_for_nodes(address: str, count: int, timeout: float = 180.0) -> int:
    """Wait (from a separate driver process) until the Ray cluster at `address` has `count` alive nodes;
    returns how many it has then."""
    code = (f"import ray, time; ray.init(address={address!r}, log_to_driver=False); end = time.time() + {timeout}\n"
            f"while sum(n['Alive'] for n in ray.nodes()) < {count} and time.time() < end: time.sleep(1)\n"
            "print(sum(n['Alive'] for n in ray.nodes()))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout + 120,
                          check=True)
    return int(done.stdout.strip().splitlines()[-1])
