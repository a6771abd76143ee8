"""Videos per second of `narrated generate` through each executor, and the size of one video task.

    setsid nice -n 19 python benchmarks/scaling_speed.py [--videos 6] [--image-size 128] \
        [--modes local1 local2 ray2]

Modes: ``local1`` (one process), ``local2`` (the spawned pool of 2), ``ray2`` (a local Ray with 2 CPUs,
one task per video, 2 in flight; Ray's start-up is timed apart, since a cluster is up before a job
comes). Run it with `setsid` so that the local pool has a scheduler autogroup of its own, as Ray's
workers do; both are given niceness 19 (`nice_autogroups`). Every mode makes the same videos (seeds
0 .. videos-1, the default 14-30 demonstrations); the script checks that each mode wrote the same
bytes as the first and prints one JSON object.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path


def dataset_bytes(root: Path) -> dict[str, bytes]:
    """Every file of a dataset but meta/info.json (which names its own --out)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != "info.json"}


def nice_autogroups(value: int = 19) -> None:
    """Give this process's scheduler autogroup, and those of its descendants, the niceness `value`.

    With autogroups on (``/proc/sys/kernel/sched_autogroup_enabled``), Linux shares the CPUs between
    sessions first, and a process's own niceness counts only inside its session. Ray starts its
    services in a session of their own, so without this a niced driver's Ray workers would compete at
    full weight with every other session, and the local pool (in the driver's session) would not.
    """
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
    family, grew = {os.getpid()}, True
    while grew:
        grown = family | {pid for pid, parent in parents.items() if parent in family}
        grew, family = grown != family, grown
    for pid in family:
        with contextlib.suppress(OSError):
            Path(f"/proc/{pid}/autogroup").write_text(str(value))


def run_mode(mode: str, args: argparse.Namespace, out: Path) -> dict:
    """Generate the dataset into `out` with `mode`; returns wall seconds and videos per second."""
    from narrated.demos.generate import Config, generate_dataset

    workers = int(mode[-1])
    executor = "ray" if mode.startswith("ray") else "local"
    startup = 0.0
    if executor == "ray":
        import ray

        began = time.perf_counter()
        ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 _node_ip_address="127.0.0.1")
        startup = time.perf_counter() - began
        nice_autogroups(args.autogroup_nice)
    config = Config(out=str(out), videos=args.videos, seed=0, image_size=args.image_size, workers=workers,
                    executor=executor)
    began = time.perf_counter()
    summary = generate_dataset(config, progress=False)
    wall = time.perf_counter() - began
    if executor == "ray":
        import ray

        ray.shutdown()
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"wall_s": round(wall, 2), "videos_per_s": round(args.videos / wall, 4), "ray_startup_s": round(startup, 2),
            "frames": summary["frames"], "mb_per_video": round(size / args.videos / 1e6, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=6)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--modes", nargs="+", default=["local1", "local2", "ray2"],
                        choices=["local1", "local2", "ray1", "ray2"])
    parser.add_argument("--autogroup-nice", type=int, default=19,
                        help="niceness of this run's scheduler autogroups, Ray's included (see nice_autogroups)")
    args = parser.parse_args()
    nice_autogroups(args.autogroup_nice)
    results: dict = {"videos": args.videos, "image_size": args.image_size}
    scratch = Path(tempfile.mkdtemp(prefix="narrated-scaling-"))
    try:
        for mode in args.modes:
            results[mode] = run_mode(mode, args, scratch / mode)
            print(mode, results[mode], flush=True)
        for mode in args.modes:
            if mode != args.modes[0]:
                results[mode]["same_bytes_as_" + args.modes[0]] = (
                    dataset_bytes(scratch / mode) == dataset_bytes(scratch / args.modes[0]))
        for ray_mode in [m for m in args.modes if m.startswith("ray")]:
            local = "local" + ray_mode[-1]
            if local in results:
                results[f"{ray_mode}_over_{local}"] = round(
                    results[ray_mode]["videos_per_s"] / results[local]["videos_per_s"], 3)
        if "local1" in results:
            results["seconds_per_video_local1"] = round(results["local1"]["wall_s"] / args.videos, 2)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
