"""Speed of the shipped reward detector: single scores vs one batched pass (analysis-by-synthesis).

Run: python benchmarks/reward_speed.py
"""

from __future__ import annotations

import time

import numpy as np
import torch

from narrated import RewardDetector


def main(candidates: int = 4096) -> None:
    torch.set_num_threads(1)
    detector = RewardDetector.load()
    sentence = "put the duck in the red box"
    rng = np.random.default_rng(0)
    corners = rng.uniform(0, 100, size=(candidates, 2))
    subjects = np.c_[corners, corners + rng.uniform(4, 20, size=(candidates, 2))]
    box = (50.0, 50.0, 75.0, 75.0)
    detector.score_boxes(sentence, subjects[0], box, (128, 128))  # warm the sentence cache
    began = time.perf_counter()
    for subject in subjects[:256]:
        detector.score_boxes(sentence, subject, box, (128, 128))
    single = (time.perf_counter() - began) / 256
    began = time.perf_counter()
    detector.score_boxes_batch(sentence, subjects, box, (128, 128))
    batched = (time.perf_counter() - began) / candidates
    print(f"score_boxes: {single * 1e6:.0f} us/call; score_boxes_batch: {batched * 1e6:.2f} us/candidate "
          f"({candidates} candidates in one pass)")


if __name__ == "__main__":
    main()
