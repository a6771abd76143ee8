"""Random-access speed of `LeRobotDataset` on a `narrated export`, and how far its frames are from the source.

Needs lerobot-dataset with a torchvision that loads (docs/datasets.md says how it ran here)::

    python benchmarks/lerobot_read_speed.py LEROBOT_FOLDER NVD_FOLDER [--items 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("lerobot")
    parser.add_argument("nvd")
    parser.add_argument("--items", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    from narrated.demos.dataset import NVDDataset
    from narrated.demos.lerobot import VIDEO_KEY

    started = time.perf_counter()
    dataset = LeRobotDataset("narrated/benchmark", root=args.lerobot)
    opened = time.perf_counter() - started
    indices = np.random.default_rng(args.seed).choice(len(dataset), min(args.items, len(dataset)), replace=False)
    started = time.perf_counter()
    items = [dataset[int(i)] for i in indices]
    seconds = time.perf_counter() - started
    source = NVDDataset(args.nvd)
    frames = {vid: list(source.read_frames(vid)) for vid in source.video_ids}
    diffs = []
    for item in items:
        episode = dataset.meta.episodes[int(item["episode_index"])]
        expected = frames[episode["narrated/video_id"]][episode["narrated/start_frame"] + int(item["frame_index"])]
        decoded = (item[VIDEO_KEY].permute(1, 2, 0).numpy() * 255).round().astype(int)
        diffs.append(np.abs(decoded - expected).mean())
    print(f"{args.lerobot}: opened in {opened:.2f} s; {len(items) / seconds:.1f} random items/s; "
          f"mean |pixel - source| {np.mean(diffs):.3f} (max per frame {np.max(diffs):.3f})")


if __name__ == "__main__":
    main()
