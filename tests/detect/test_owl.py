"""The open-vocabulary detector (OWLv2) and real-video datasets it fills: loading, thresholds, boxes into
frames.parquet, fine-tuning on an ingested simulated video with no simulator boxes, and the one-line errors."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from narrated.demos.format import NVDDataset
from narrated.detect import PhraseMatcher, match_goal
from narrated.detect.base import Detection

pytest.importorskip("transformers")

from narrated.detect.owl import DEFAULT_OWLV2, DetectorError, OWLv2Detector, query_texts  # noqa: E402


def images(count: int, size=(48, 64)) -> list[np.ndarray]:
    return [np.random.default_rng(i).integers(0, 256, (*size, 3), dtype=np.uint8) for i in range(count)]


def test_tiny_model_loads_by_the_real_path_and_batches(tiny_owlv2):
    detector = OWLv2Detector(str(tiny_owlv2), threshold=0.0, batch_size=2)
    found = detector.detect_batch(images(5), ["yellow duck", "my thermos"])
    assert len(found) == 5 and all(found)
    for detections in found:
        assert {d.label for d in detections} <= {"yellow duck", "my thermos"}
        for d in detections:
            x1, y1, x2, y2 = d.box
            assert 0 <= x1 < x2 <= 64 and 0 <= y1 < y2 <= 48 and 0.0 <= d.score <= 1.0
    one_pass = OWLv2Detector(str(tiny_owlv2), threshold=0.0, batch_size=8).detect_batch(images(5),
                                                                                       ["yellow duck", "my thermos"])
    assert [len(f) for f in found] == [len(f) for f in one_pass]
    flat = np.array([d.box for f in found for d in f]), np.array([d.box for f in one_pass for d in f])
    np.testing.assert_allclose(*flat, atol=1e-3)
    assert detector.describe()["name"] == "owlv2" and detector.describe()["threshold"] == 0.0
    assert detector(images(1)[0], queries=["cup"])[0].label == "cup"


def test_threshold_drops_detections(tiny_owlv2):
    everything = OWLv2Detector(str(tiny_owlv2), threshold=0.0).detect_batch(images(4), ["duck", "bowl"])
    middle = float(np.median([d.score for f in everything for d in f]))
    counts = []
    for threshold in (0.0, middle, 1.0):
        found = OWLv2Detector(str(tiny_owlv2), threshold=threshold).detect_batch(images(4), ["duck", "bowl"])
        assert all(d.score >= threshold for f in found for d in f)
        counts.append(sum(len(f) for f in found))
    assert counts[0] > counts[1] >= counts[2] == 0


def test_queries_add_catalogue_synonyms_with_the_colour():
    texts = query_texts("yellow duck")
    assert texts[0] == "yellow duck" and "yellow rubber duck" in texts and all(t.startswith("yellow ") for t in texts)
    assert query_texts("my  coffee thermos") == ["my coffee thermos"]


def test_matcher_finds_a_detection_labelled_with_the_phrase():
    thermos, mat = Detection("my coffee thermos", (1, 1, 5, 5), 0.2), Detection("cork mat", (6, 6, 9, 9), 0.2)
    assert match_goal("my coffee thermos", "cork mat", [mat, thermos], PhraseMatcher(min_score=0.1)) == (thermos, mat)
    assert match_goal("my coffee thermos", "cork mat", [mat, thermos], PhraseMatcher(min_score=0.5)) is None


def test_missing_weights_name_the_download(tmp_path, monkeypatch):
    for folder in (tmp_path / "absent", tmp_path):
        with pytest.raises(DetectorError, match="huggingface-cli download google/owlv2"):
            OWLv2Detector(str(folder))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "empty-cache"))
    with pytest.raises(DetectorError, match="not in the Hugging Face cache.*huggingface-cli download"):
        OWLv2Detector(DEFAULT_OWLV2)
    with pytest.raises(DetectorError, match="unknown detector"):
        from narrated.detect.owl import build_detector

        build_detector("yolo")


# ------------------------------------------------------------------------------ ingested simulated video


@pytest.fixture(scope="module")
def simulated(tiny_dataset_factory) -> tuple[Path, Path]:
    """A generated video and its WebVTT, to be ingested as if real (no simulator boxes)."""
    root = tiny_dataset_factory(videos=1, seed=3, demos=4, image_size=64)
    vid = NVDDataset(root).video_ids[0]
    return root / "videos" / f"{vid}.mp4", root / "narration" / f"{vid}.vtt"


@pytest.fixture(scope="module")
def ingested(simulated, tiny_owlv2, tmp_path_factory) -> Path:
    from narrated.demos.ingest import Config, ingest

    video, vtt = simulated
    out = tmp_path_factory.mktemp("real") / "data"
    summary = ingest(Config(video=str(video), transcript=vtt, out=out, detector=f"owlv2:{tiny_owlv2}",
                            detector_threshold=0.0, detect_stride=4))
    assert summary["detection"]["demos"] == summary["parsed"] > 0
    return out


def test_ingest_with_detector_fills_the_frames_the_reward_needs(ingested):
    from narrated.detect.video import demonstrations

    data = NVDDataset(ingested)
    assert data.info["has_ground_truth"] is False and data.info["detector"]["name"] == "owlv2"
    assert data.info["detector"]["stride"] == 4
    table = pq.read_table(ingested / "frames.parquet")
    assert not [c for c in table.column_names if c.startswith("gt_")]
    rows = table.to_pylist()
    demos = demonstrations(data.narration(data.video_ids[0]), len(rows), data.fps, 3, 4)
    wanted = {f for d in demos for f in d.frames}
    assert {r["frame_index"] for r in rows if r["boxes"]} == wanted
    assert all("score" in box and box["object_id"] is None for r in rows for box in r["boxes"])
    per_video = pq.read_table(ingested / "frames" / f"{data.video_ids[0]}.parquet").to_pylist()
    assert [r["boxes"] for r in per_video] == [r["boxes"] for r in rows]


def test_finetune_on_an_ingested_video(ingested, tmp_path):
    from narrated.reward.finetune import Config, finetune

    config = Config(data=ingested, out=tmp_path / "ck", init=None, train=replace(Config.train, epochs=2),
                    progress=False, runs=tmp_path / "runs")
    _, _, demos, history = finetune(config)
    assert demos.segments > 0 and len(demos.positives) > 0 and len(history) == 2
    assert (tmp_path / "ck" / "model.safetensors").is_file()


def test_detect_command_refills_and_thresholds_discard(ingested, tiny_owlv2, tmp_path, capsys):
    import shutil

    from narrated.cli import main

    copy = tmp_path / "copy"
    shutil.copytree(ingested, copy)
    main(["detect", "--data", str(copy), "--detector", f"owlv2:{tiny_owlv2}", "--detector-threshold", "0.3",
          "--stride", "100"])
    assert "demonstrations have their subject and object detected" in capsys.readouterr().out
    info = json.loads((copy / "meta" / "info.json").read_text())
    assert info["detector"]["threshold"] == 0.3 and info["detector"]["stride"] == 100
    rows = pq.read_table(copy / "frames.parquet").to_pylist()
    assert all(box["score"] >= 0.3 for r in rows for box in r["boxes"])
    assert sum(map(len, (r["boxes"] for r in rows))) < sum(
        map(len, (r["boxes"] for r in pq.read_table(ingested / "frames.parquet").to_pylist())))
    with pytest.raises(SystemExit) as stopped:
        main(["detect", "--data", str(copy), "--detector", f"owlv2:{tiny_owlv2}", "--detector-threshold", "1.0"])
    assert stopped.value.code == 2
    assert "no demonstration has its subject and object detected above 1" in capsys.readouterr().err


def test_detect_refuses_simulated_data_and_videos_without_frames(simulated, tiny_owlv2, tmp_path):
    from narrated.demos.ingest import Config, ingest
    from narrated.detect.command import Config as DetectConfig
    from narrated.detect.command import run

    with pytest.raises(SystemExit, match="a simulated dataset"):
        run(DetectConfig(data=simulated[0].parent.parent, detector=f"owlv2:{tiny_owlv2}"))
    import wave

    from narrated.demos.format import DatasetError

    audio_only = tmp_path / "voice.wav"
    with wave.open(str(audio_only), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(16000)
        out.writeframes(np.zeros(32000, dtype=np.int16).tobytes())
    with pytest.raises(DatasetError, match="no video frames|cannot be decoded"):
        ingest(replace(Config(video=str(audio_only), transcript=simulated[1], out=tmp_path / "o"),
                       detector=f"owlv2:{tiny_owlv2}"))


def test_reward_detector_scores_a_plain_image(tiny_owlv2):
    from narrated import RewardDetector
    from narrated.reward.detector import ObjectNotFoundError

    image = images(1, (64, 64))[0]
    reward = RewardDetector.load(detector=OWLv2Detector(str(tiny_owlv2), threshold=0.0))
    assert np.isfinite(reward.score(image, "the duck is in the red box"))
    assert isinstance(reward.reward(image, "put my thermos left of the kettle"), bool)
    strict = RewardDetector.load(detector=OWLv2Detector(str(tiny_owlv2), threshold=1.0))
    with pytest.raises(ObjectNotFoundError, match="not in view"):
        strict.score(image, "the duck is in the red box")


def test_plot_draws_score_over_time_for_an_ingested_video(ingested, tmp_path):
    from narrated import RewardDetector
    from narrated.reward.figures import draw_score_over_time

    detectors = {"HardNeg": RewardDetector.load()}
    path = draw_score_over_time(detectors, ingested, tmp_path)
    assert path.is_file() and path.stat().st_size > 1000



@pytest.mark.slow
def test_real_owlv2_finds_the_simulated_objects(simulated, real_weights):
    model = real_weights("NARRATED_OWLV2", DEFAULT_OWLV2)
    data = NVDDataset(simulated[0].parent.parent)
    frame = next(iter(data.read_frames(data.video_ids[0])))
    truth = data.video_frames(data.video_ids[0]).to_pylist()[0]["boxes"]
    found = OWLv2Detector(model, threshold=0.1)(frame, queries=[row["label"] for row in truth])
    assert real_weights.hits(found, truth) >= len(truth) // 2, f"found {found} for {truth}"
