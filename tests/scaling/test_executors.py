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
    with pytest.raises(ConfigError, match="--executor 'slurm' is not one of"):
        benchmark.Config(executor="slurm")
