"""The paper's reward figures, drawn for two checkpoints (pretrained vs fine-tuned):

* ``retrieval.png`` (Fig. 4): the top-5 of 75 images of the same two objects (an orange and a bowl) in
  diverse configurations, per relation, ranked by score - predicted threshold, the quantity the reward
  decides by (for one sentence the threshold is one number, so the order is the raw score's); wrong ones
  framed in red.
* ``attention.png`` (Fig. 5): BiLSTM attention weights over the words of sentences no training set
  contains.
* ``score_over_time.png`` (Fig. 6): the score minus the predicted threshold over the frames of a test
  video (evaluation seeds), for each segment's utterance, with the segment boundaries.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RETRIEVAL_RELATIONS = ("in", "left of", "behind")
UNSEEN_SENTENCES = (
    "could you please drop the tangerine right into the dish",
    "make sure the orange ends up over on the left side of the bowl",
    "the little ball should sit at the back of the crate",
    "finally the duckie is set to the right hand side of the mug",
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path) -> Path:
    """Lay out, write and close a figure; its path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def retrieval_pool(count: int = 75, seed: int = 0, reference: str = "bowl"):
    """`count` renders of an orange and `reference` in turn "in" (a container) or "on" (a flat top), the four
    directional relations and at random: (rgb list, (count, 2, 4) subject and object boxes, truths).

    The figure's pool is the default, the bowl; ``reference="book"`` is the same protocol for "on".
    """
    from narrated.reward.scenes import PairRenderer
    from narrated.seeds import BENCHMARK_SEED_BASE, RETRIEVAL_SEED_OFFSET
    from narrated.sim.assets import asset

    rng = np.random.default_rng(BENCHMARK_SEED_BASE + RETRIEVAL_SEED_OFFSET + seed)
    renderer = PairRenderer((128, 128))
    images, boxes, truths = [], [], []
    support = "in" if asset(reference).is_container else "on"
    placements = (support, "behind", "in front of", "left of", "right of", "random")
    try:
        while len(images) < count:
            placement = placements[len(images) % len(placements)]
            rendered = renderer.render_pair(asset("orange"), asset(reference), placement, rng, ("orange", "blue"))
            if rendered is not None:
                images.append(renderer.last_rgb)
                boxes.append(rendered[:2])
                truths.append(rendered[2])
    finally:
        renderer.close()
    return images, np.array(boxes, dtype=np.float32), truths


def retrieval_order(detector, sentence: str, boxes: np.ndarray, image_size: tuple[int, int] = (128, 128),
                    ) -> np.ndarray:
    """Indices of the pool's (N, 2, 4) subject and object `boxes`, best first by score - predicted threshold
    under `sentence` (the reward's decision margin: > 0 is a success)."""
    scores = np.asarray(detector.score_boxes_batch(sentence, boxes[:, 0], boxes[:, 1], image_size), dtype=np.float64)
    return np.argsort(-(scores - detector.threshold(sentence)), kind="stable")  # ties as top_k_precision breaks them


def draw_retrieval(detectors: dict, out: Path, seed: int = 0) -> Path:
    """Top-5 retrieval per relation for each detector (rows), as in the paper's Fig. 4, ranked by
    `retrieval_order`."""
    plt = _plt()
    images, boxes, truths = retrieval_pool(seed=seed)
    rows = [(name, relation) for name in detectors for relation in RETRIEVAL_RELATIONS]
    fig, axes = plt.subplots(len(rows), 5, figsize=(7.5, 1.6 * len(rows)))
    for row, (name, relation) in enumerate(rows):
        order = retrieval_order(detectors[name], f"the orange is {relation} the bowl", boxes)
        for column, index in enumerate(order[:5]):
            ax = axes[row, column]
            ax.imshow(images[index])
            wrong = relation not in truths[index]
            for spine in ax.spines.values():
                spine.set_edgecolor("red" if wrong else "green")
                spine.set_linewidth(3)
            ax.set_xticks([])
            ax.set_yticks([])
        axes[row, 0].set_ylabel(f"{name}\n{relation}", fontsize=7)
    fig.suptitle("Top-5 of 75 images by score - threshold (red = wrong)", fontsize=9)
    return _save(plt, fig, Path(out) / "retrieval.png")


def draw_attention(detectors: dict, out: Path, sentences=UNSEEN_SENTENCES) -> Path:
    """Attention weights over the words of unseen sentences, one panel per sentence."""
    plt = _plt()
    fig, axes = plt.subplots(len(sentences), 1, figsize=(8, 1.5 * len(sentences)))
    for ax, sentence in zip(np.atleast_1d(axes), sentences, strict=True):
        width = 0.8 / len(detectors)
        for index, (name, detector) in enumerate(detectors.items()):
            words, weights = zip(*detector.attention(sentence), strict=True)
            ax.bar(np.arange(len(words)) + index * width, weights, width, label=name)
        ax.set_xticks(np.arange(len(words)) + 0.4 - width / 2, words, fontsize=7)
        ax.set_ylim(0, 1)
        ax.tick_params(axis="y", labelsize=6)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("BiLSTM attention on unseen sentences", fontsize=9)
    return _save(plt, fig, Path(out) / "attention.png")


def draw_score_over_time(detectors: dict, dataset: Path, out: Path, segments: int = 6) -> Path:
    """Score minus threshold over the frames of a test video, per segment's utterance.

    Frames without detections of the utterance's objects (for an ingested video: those the detector did
    not run on, or found nothing confident in) are left out; the line joins the frames that have them.
    """
    from narrated.demos.dataset import NVDDataset
    from narrated.demos.segment import segment
    from narrated.detect import detections_from_boxes, match_goal, matcher_for_dataset
    from narrated.language import ParseError

    plt = _plt()
    data = NVDDataset(dataset)
    matcher = matcher_for_dataset(data.info)
    video = data.video_ids[0]
    table = data.video_frames(video).select(["frame_index", "boxes"]).to_pylist()
    size = tuple(int(v) for v in data.info.get("image_size", (128, 128)))
    fig, ax = plt.subplots(figsize=(10, 3))
    segments = segment(data.narration(video), len(table), data.fps)[:segments]
    for seg in segments:
        frames = range(seg.start_frame, min(seg.end_frame + 1, len(table)))
        try:
            goal = detectors[next(iter(detectors))].parse(seg.utterance)
        except ParseError:
            continue
        found = {f: match_goal(goal.subject, goal.object, detections_from_boxes(table[f]["boxes"]), matcher)
                 for f in frames}
        shown = [f for f in frames if found[f] is not None]
        for index, (name, detector) in enumerate(detectors.items()):
            values = [detector.score_boxes(seg.utterance, found[f][0].box, found[f][1].box, size)
                      - detector.threshold(seg.utterance) for f in shown]
            ax.plot(shown, values, color=f"C{index}", marker="." if len(shown) < len(frames) else None, ms=3,
                    label=name if seg is segments[0] else None)
        ax.axvline(seg.start_frame, color="grey", lw=0.6)
        ax.text(seg.start_frame + 0.5, ax.get_ylim()[1] if ax.get_ylim()[1] > 0 else 1, seg.utterance[:28],
                fontsize=5, va="top")
    ax.axhline(0, color="black", lw=0.6)
    ax.set_xlabel("frame")
    ax.set_ylabel("score - threshold")
    ax.legend(fontsize=7)
    return _save(plt, fig, Path(out) / "score_over_time.png")


def test_video(cache: Path) -> Path:
    """One generated video from the evaluation seeds (cached)."""
    from narrated.caches import note_redone
    from narrated.demos.generate import Config as GenerateConfig
    from narrated.demos.generate import generate_dataset
    from narrated.seeds import EVAL_SEED_BASE

    out = Path(cache) / "nvd_test_video"
    # Also when it is there: generate checks what it would skip and makes a damaged video again.
    note_redone(out, generate_dataset(GenerateConfig(out=out, videos=1, seed=EVAL_SEED_BASE, min_demos=8,
                                                     max_demos=8), progress=False))
    return out


def draw_all(pretrained: Path, finetuned: Path, out: Path, cache: Path = Path("data/cache"),
             data: Path | None = None) -> list[Path]:
    """All three figures for a pretrained and a fine-tuned checkpoint (score over time: on the first video
    of `data` when given, e.g. an ingested one, else on a generated test video)."""
    from narrated.reward.detector import RewardDetector

    detectors = {"Pretrained": RewardDetector.load(pretrained), "HardNeg": RewardDetector.load(finetuned)}
    Path(out).mkdir(parents=True, exist_ok=True)  # after the checkpoints load: a refused one leaves nothing
    return [
        draw_retrieval(detectors, out),
        draw_attention(detectors, out),
        draw_score_over_time(detectors, data if data is not None else test_video(cache), out),
    ]
