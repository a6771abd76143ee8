"""`--executor ray` gives the same dataset as the local pool, and survives a killed worker."""

from __future__ import annotations

import json
import threading
import time

import pytest
from scaling_helpers import SMALL, dataset_files

from narrated.demos.generate import Config, generate_dataset, video_id
from narrated.errors import ConfigError
from narrated.executors import LocalExecutor, RayExecutor, Resources, make_executor


def test_executors_return_every_item_once(local_ray):
    items = [[i, "x"] for i in range(5)]  # json.dumps: a function the Ray workers can import
    for executor in (LocalExecutor(1), RayExecutor(workers=2)):
        with executor:
            results = dict(executor.map(json.dumps, items, Resources(cpus=1)))
        assert results == {i: json.dumps(item) for i, item in enumerate(items)}
    assert local_ray.is_initialized()  # the executor did not shut down a Ray it did not start


def test_executor_choice_is_checked():
    with pytest.raises(ConfigError, match="--executor 'dask' is not one of local, ray"):
        make_executor("dask")
    with pytest.raises(ConfigError, match="--ray-address is given but --executor is local"):
        Config(out="x", ray_address="auto")


def test_ray_generate_is_byte_identical_to_local(local_ray, local_reference, tmp_path):
    out = tmp_path / "ray"
    generate_dataset(Config(out=str(out), videos=2, seed=0, executor="ray", workers=2, **SMALL), progress=False)
    ours, theirs = dataset_files(out), dataset_files(local_reference)
    assert sorted(ours) == sorted(theirs)
    for rel in ("frames.parquet", "meta/info.json", "meta/episodes.jsonl", f"narration/{video_id(0)}.vtt",
                f"narration/{video_id(1)}.vtt", f"videos/{video_id(1)}.mp4"):
        assert ours[rel] == theirs[rel], rel
    assert ours == theirs


def _kill_first_task(psutil, killed: list[int], deadline: float) -> None:
    """SIGKILL the first Ray worker seen running a video (its process title names the task)."""
    while time.monotonic() < deadline and not killed:
        for proc in psutil.process_iter(["pid", "cmdline"]):
            if any("_worker_job" in part for part in proc.info["cmdline"] or ()):
                time.sleep(0.5)  # let it get into the video
                proc.kill()
                killed.append(proc.info["pid"])
                return
        time.sleep(0.05)


@pytest.mark.slow  # kills Ray workers and waits for the retries: 56 s at a load of ~19
def test_killed_ray_worker_is_retried_and_each_video_lands_once(local_ray, local_reference, tmp_path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "killed"
    killed: list[int] = []
    killer = threading.Thread(target=_kill_first_task, args=(psutil, killed, time.monotonic() + 60), daemon=True)
    killer.start()
    summary = generate_dataset(Config(out=str(out), videos=3, seed=0, executor="ray", workers=2, **SMALL),
                               progress=False)
    killer.join()
    assert killed, "no Ray worker was seen running a video"
    assert summary["videos"] == 3
    episodes = [json.loads(line) for line in (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    assert [e["video_id"] for e in episodes] == [video_id(s) for s in range(3)]
    assert not [p for p in out.rglob(".*") if ".tmp" in p.name]  # no half-written file left
    import pyarrow.parquet as pq

    table = pq.read_table(out / "frames.parquet")
    assert table.num_rows == sum(e["n_frames"] for e in episodes)  # each video's frames once
    for seed in (0, 1):  # the videos the local run made too are byte for byte the same
        rel = f"frames/{video_id(seed)}.parquet"
        assert (out / rel).read_bytes() == (local_reference / rel).read_bytes()
    assert generate_dataset(Config(out=str(out), videos=3, seed=0, executor="ray", workers=2, **SMALL),
                            progress=False)["skipped"] == 3


def test_benchmark_rewards_runs_one_unit_per_seed_in_seed_order(monkeypatch, tmp_path):
    from narrated.reward import benchmark

    monkeypatch.setattr(benchmark, "run_seed", lambda config, seed: {"seed": seed, "videos": config.videos})
    config = benchmark.Config(out=tmp_path / "r", cache=tmp_path / "c", seeds=3, videos=2)
    assert benchmark.run_seeds(config) == [{"seed": s, "videos": 2} for s in range(3)]
    with pytest.raises(ConfigError, match="--executor must be one of local, ray; got 'slurm'"):
        benchmark.Config(executor="slurm")  # the Literal field, checked by check_fields before check_executor


def test_gpus_per_run_are_checked_and_the_local_pool_refuses_them():
    from narrated.executors import check_executor

    check_executor("ray", None, 1)
    check_executor("local", None, 0)
    with pytest.raises(ConfigError, match="--gpus-per-run 1 asks Ray to give each run a GPU, but --executor is local"):
        check_executor("local", None, 1)
    for bad in (-1, float("nan"), True, "1"):
        with pytest.raises(ConfigError, match="--gpus-per-run must be a number >= 0"):
            check_executor("ray", None, bad)
    with pytest.raises(ConfigError, match=r"Resources\(gpus=-0.5\)"):
        Resources(gpus=-0.5)
    with pytest.raises(ConfigError, match="--executor is local"):  # also at the seam itself, not only the flag
        list(LocalExecutor(1).map(json.dumps, [1], Resources(cpus=1, gpus=1)))


def test_ray_refuses_more_gpus_than_the_cluster_has(local_ray):
    assert local_ray.cluster_resources().get("GPU", 0) == 0  # the tests' Ray: 2 CPUs, no GPU
    with RayExecutor(workers=1) as executor, pytest.raises(ConfigError, match="the Ray cluster has 0 GPUs"):
        list(executor.map(json.dumps, [1], Resources(cpus=1, gpus=1)))


GPU_TASK = """
import json, os, sys
import ray
from narrated.executors import RayExecutor, Resources

def where(_):
    return {"gpu_ids": [str(g) for g in ray.get_gpu_ids()], "visible": os.environ.get("CUDA_VISIBLE_DEVICES")}

ray.init(address="local", num_cpus=2, num_gpus=2, include_dashboard=False, log_to_driver=False,
         _node_ip_address="127.0.0.1")  # two GPUs declared (none needed): Ray hands them out all the same
with RayExecutor(workers=2) as executor:
    print(json.dumps(dict(executor.map(where, [0, 1], Resources(cpus=1, gpus=1)))))
"""


@pytest.mark.slow  # starts a second Ray cluster of its own (fake GPUs): 65 s at a load of ~19
def test_ray_tasks_get_the_gpus_they_ask_for(tmp_path):
    """Each task with ``Resources(gpus=1)`` is given one GPU of its own (a local Ray declared with 2 GPUs, in a
    process of its own: ~12 s)."""
    import subprocess
    import sys

    pytest.importorskip("ray")
    done = subprocess.run([sys.executable, "-c", GPU_TASK], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, check=True)
    given = json.loads(done.stdout.strip().splitlines()[-1])
    assert [len(g["gpu_ids"]) for g in given.values()] == [1, 1]  # one GPU each, told to CUDA too
    assert all(g["visible"] == g["gpu_ids"][0] for g in given.values())
