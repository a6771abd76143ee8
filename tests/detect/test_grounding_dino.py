"""Grounding DINO behind the open-vocabulary seam: a tiny random-weight model built from a config, loaded by
the real loading path; phrases back as labels, the box and text thresholds, batching, `narrated detect` on
an ingested video, and the one-line errors naming the download."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from narrated.demos.format import NVDDataset

pytest.importorskip("transformers")

from narrated.detect.grounding_dino import (  # noqa: E402
    DEFAULT_GROUNDING_DINO,
    GroundingDinoDetector,
    prompt_of,
)
from narrated.detect.open_vocab import DetectorError, build_detector, parse_detector  # noqa: E402


def images(count: int, size=(48, 64)) -> list[np.ndarray]:
    return [np.random.default_rng(i).integers(0, 256, (*size, 3), dtype=np.uint8) for i in range(count)]


def test_tiny_model_loads_by_the_real_path_labels_phrases_and_batches(tiny_grounding_dino):
    detector = build_detector(f"grounding-dino:{tiny_grounding_dino}", threshold=0.0, batch_size=2)
    assert isinstance(detector, GroundingDinoDetector)
    found = detector.detect_batch(images(5), ["Yellow  duck", "my thermos"])
    assert len(found) == 5 and all(found)
    for detections in found:
        assert {d.label for d in detections} == {"Yellow duck", "my thermos"}  # the phrases as asked
        assert max(sum(d.label == p for d in detections) for p in ("Yellow duck", "my thermos")) <= 3
        for d in detections:
            x1, y1, x2, y2 = d.box
            assert 0 <= x1 < x2 <= 64 and 0 <= y1 < y2 <= 48 and 0.0 <= d.score <= 1.0
    one_pass = GroundingDinoDetector(str(tiny_grounding_dino), threshold=0.0, batch_size=8).detect_batch(
        images(5), ["Yellow  duck", "my thermos"])
    assert [len(f) for f in found] == [len(f) for f in one_pass]
    np.testing.assert_allclose(np.array([d.box for f in found for d in f]),
                               np.array([d.box for f in one_pass for d in f]), atol=1e-3)
    described = detector.describe()
    assert described["name"] == "grounding-dino" and described["threshold"] == 0.0
    assert described["text_threshold"] == 0.25 and described["parameters"] < 500_000
    assert detector(images(1)[0], queries=["cup"])[0].label == "cup"


def test_box_and_text_thresholds_drop_detections(tiny_grounding_dino):
    folder = str(tiny_grounding_dino)
    everything = GroundingDinoDetector(folder, threshold=0.0, text_threshold=0.0).detect_batch(images(4), ["duck"])
    middle = float(np.median([d.score for f in everything for d in f]))
    counts = []
    for threshold in (0.0, middle, 1.0):
        found = GroundingDinoDetector(folder, threshold=threshold, text_threshold=0.0).detect_batch(images(4), ["duck"])
        assert all(d.score >= threshold for f in found for d in f)
        counts.append(sum(len(f) for f in found))
    assert counts[0] > counts[1] >= counts[2] == 0
    assert not any(GroundingDinoDetector(folder, threshold=0.0, text_threshold=1.0).detect_batch(images(4), ["duck"]))
    with pytest.raises(DetectorError, match="text threshold must be in"):
        GroundingDinoDetector(folder, text_threshold=1.5)


def test_prompts_put_phrases_first_map_tokens_back_and_split_when_too_long(tiny_grounding_dino):
    prompt, spans = prompt_of(["Duck", "bowl", "rubber duck"], np.array([0, 1, 0]))
    assert prompt == "duck . bowl . rubber duck ."
    assert [prompt[s:e] for s, e, _ in spans] == ["duck", "bowl", "rubber duck"] and [g for *_, g in spans] == [0, 1, 0]
    detector = GroundingDinoDetector(str(tiny_grounding_dino), threshold=0.0, text_threshold=0.0)
    [(prompt, groups)] = detector.prompts(["duck", "rubber duck", "bowl"], np.array([0, 0, 1]))
    assert prompt == "duck . bowl . rubber duck ." and groups.size == 64
    tokens = detector.processor.tokenizer(prompt)["input_ids"]  # letter-level: [CLS] d u c k . b o w l . ...
    assert groups[:12].tolist() == [-1, 0, 0, 0, 0, -1, 1, 1, 1, 1, -1, 0] and tokens[5] == 1012
    many = [f"object number {i}" for i in range(8)]  # 8 x 16 tokens: more than the tiny model's 64
    split = detector.prompts(many, np.arange(8))
    assert len(split) > 1 and sorted(g for _, groups in split for g in set(groups.tolist()) - {-1}) == list(range(8))
    found = detector.detect_batch(images(2), many)
    assert all({d.label for d in f} == set(many) for f in found)
    with pytest.raises(DetectorError, match="longer than Grounding DINO's 64-token prompt"):
        detector.detect_batch(images(1), [" ".join(["object"] * 12)])  # 72 letters


def test_missing_weights_name_the_download(tmp_path, monkeypatch):
    for folder in (tmp_path / "absent", tmp_path):
        with pytest.raises(DetectorError, match="huggingface-cli download IDEA-Research/grounding-dino-tiny") as error:
            build_detector(f"grounding-dino:{folder}")
        assert "\n" not in str(error.value) and "--detector grounding-dino:grounding-dino" in str(error.value)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "empty-cache"))
    with pytest.raises(DetectorError, match="cannot load Grounding DINO weights .*not in the Hugging Face cache"):
        build_detector("grounding-dino")
    assert parse_detector("Grounding_DINO") == ("grounding-dino", DEFAULT_GROUNDING_DINO)
    with pytest.raises(DetectorError, match="unknown detector 'dino'.*grounding-dino"):
        parse_detector("dino")


def test_owlv2_folder_is_not_grounding_dino(tiny_owlv2):
    with pytest.raises(DetectorError, match="not Grounding DINO|cannot load Grounding DINO"):
        GroundingDinoDetector(str(tiny_owlv2))


@pytest.fixture(scope="module")
def ingested(tiny_dataset_factory, tmp_path_factory) -> Path:
    """A generated video ingested as if real from its WebVTT, without a detector (empty boxes)."""
    from narrated.demos.ingest import Config, ingest

    root = tiny_dataset_factory(videos=1, seed=3, demos=4, image_size=64)
    vid = NVDDataset(root).video_ids[0]
    out = tmp_path_factory.mktemp("real-gd") / "data"
    ingest(Config(video=str(root / "videos" / f"{vid}.mp4"), transcript=root / "narration" / f"{vid}.vtt", out=out))
    return out


def test_detect_command_fills_boxes_with_grounding_dino(ingested, tiny_grounding_dino, tmp_path, capsys):
    from narrated.cli import main
    from narrated.detect.video import demonstrations

    copy = tmp_path / "copy"
    shutil.copytree(ingested, copy)
    assert not any(r["boxes"] for r in pq.read_table(copy / "frames.parquet").to_pylist())
    main(["detect", "--data", str(copy), "--detector", f"grounding-dino:{tiny_grounding_dino}",
          "--detector-threshold", "0", "--stride", "4"])
    assert "with grounding-dino" in capsys.readouterr().out
    info = json.loads((copy / "meta" / "info.json").read_text())
    assert info["detector"]["name"] == "grounding-dino" and info["detector"]["text_threshold"] == 0.25
    data = NVDDataset(copy)
    rows = pq.read_table(copy / "frames.parquet").to_pylist()
    demos = demonstrations(data.narration(data.video_ids[0]), len(rows), data.fps, 3, 4)
    assert {r["frame_index"] for r in rows if r["boxes"]} == {f for d in demos for f in d.frames}
    phrases = {" ".join(p.split()) for d in demos for p in (d.subject, d.object)}
    assert {box["label"] for r in rows for box in r["boxes"]} <= phrases
    assert all(box["score"] >= 0.0 and box["object_id"] is None for r in rows for box in r["boxes"])


def test_reward_detector_scores_a_plain_image_with_grounding_dino(tiny_grounding_dino):
    from narrated import RewardDetector
    from narrated.reward.detector import ObjectNotFoundError

    image = images(1, (64, 64))[0]
    reward = RewardDetector.load(detector=GroundingDinoDetector(str(tiny_grounding_dino), threshold=0.0))
    assert np.isfinite(reward.score(image, "the duck is in the red box"))
    strict = RewardDetector.load(detector=GroundingDinoDetector(str(tiny_grounding_dino), threshold=1.0))
    with pytest.raises(ObjectNotFoundError, match="not in view"):
        strict.score(image, "the duck is in the red box")



@pytest.mark.slow
def test_real_grounding_dino_finds_the_simulated_objects(tiny_dataset_factory, real_weights):
    model = real_weights("NARRATED_GROUNDING_DINO", DEFAULT_GROUNDING_DINO)
    data = NVDDataset(tiny_dataset_factory(videos=1, seed=3, demos=4, image_size=64))
    frame = next(iter(data.read_frames(data.video_ids[0])))
    truth = data.video_frames(data.video_ids[0]).to_pylist()[0]["boxes"]
    found = GroundingDinoDetector(model, threshold=0.35)(frame, queries=[row["label"] for row in truth])
    assert real_weights.hits(found, truth) >= len(truth) // 2, f"found {found} for {truth}"
