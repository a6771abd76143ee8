"""Detections from simulator renders, noise model, phrase matching, the optional Faster R-CNN loader."""

from __future__ import annotations

import pytest

from narrated.detect import Detection, NoiseModel, PhraseMatcher, SegmentationDetector, match_goal, read_phrase
from narrated.detect.frcnn import torchvision_available


@pytest.fixture(scope="module")
def view():
    from narrated.sim import TabletopScene

    with TabletopScene(with_robot=False) as scene:
        scene.add_object("box", (0.0, 0.0), color="red")
        scene.add_object("duck", (0.0, -0.1), color="yellow")
        yield scene.render()


def test_segmentation_detector_reads_labels_and_boxes(view):
    detections = SegmentationDetector()(view)
    assert sorted(d.label for d in detections) == ["red box", "yellow duck"]
    assert all(d.score == 1.0 and d.box[2] > d.box[0] for d in detections)


def test_noise_is_seeded(view):
    noisy = NoiseModel(jitter=0.1, score_beta=(8, 1.5))
    first = SegmentationDetector(noisy, seed=1)(view)
    assert first == SegmentationDetector(noisy, seed=1)(view)
    assert first != SegmentationDetector()(view)
    assert SegmentationDetector(NoiseModel(miss_rate=1.0))(view) == []


def test_view_without_segmentation_is_refused(view):
    from narrated.sim.scene import View

    with pytest.raises(ValueError, match="segmentation"):
        SegmentationDetector()(View(view.rgb, None, {}, {}))


def test_read_phrase_colour_and_name():
    assert read_phrase("the orange").color is None and read_phrase("the orange").spec.name == "orange"
    info = read_phrase("small red rubber duck")
    assert (info.spec.name, info.color) == ("duck", "red")


def test_matching_by_catalogue_names():
    detections = [Detection("yellow duck", (0, 0, 5, 5)), Detection("red box", (10, 10, 20, 20)),
                  Detection("orange cube", (30, 30, 35, 35)), Detection("blue box", (40, 40, 50, 50))]
    matcher = PhraseMatcher(use_embeddings=False)
    assert matcher.match("rubber duckie", detections).label == "yellow duck"
    assert matcher.match("blue crate", detections).label == "blue box"
    assert matcher.match("green duck", detections) is None
    assert matcher.match("orange", detections) is None  # the fruit, not the orange cube
    assert matcher.match("zebra", detections) is None
    subject, obj = match_goal("duck", "red box", detections, matcher)
    assert (subject.label, obj.label) == ("yellow duck", "red box")
    low = [Detection("yellow duck", (0, 0, 5, 5), score=0.2)]
    assert matcher.match("duck", low) is None


@pytest.mark.skipif(not PhraseMatcher().use_embeddings, reason="needs the embeddings extra")
def test_matching_by_embedding():
    detections = [Detection("yellow duck", (0, 0, 5, 5)), Detection("red box", (10, 10, 20, 20))]
    assert PhraseMatcher().match("the rubber duckling", detections).label == "yellow duck"


@pytest.mark.skipif(not torchvision_available(), reason="needs torchvision")
def test_faster_rcnn_loads_a_local_checkpoint(tmp_path):
    import numpy as np
    import torch
    from torchvision.models.detection import fasterrcnn_resnet50_fpn

    from narrated.detect.frcnn import FasterRCNNDetector

    torch.manual_seed(0)
    saved = fasterrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=91).state_dict()
    torch.save(saved, tmp_path / "frcnn.pth")
    detector = FasterRCNNDetector(tmp_path / "frcnn.pth", min_score=0.0)
    loaded = detector.model.state_dict()
    assert loaded.keys() == saved.keys() and all(torch.equal(loaded[k], saved[k]) for k in saved)
    found = detector(np.zeros((64, 64, 3), dtype=np.uint8))
    assert all(isinstance(d, Detection) and d.label in detector.categories and 0 <= d.box[0] <= d.box[2] <= 64
               for d in found)


def test_faster_rcnn_outputs_become_named_detections_above_min_score():
    import numpy as np
    import torch

    from narrated.detect.frcnn import COCO_CATEGORIES, FasterRCNNDetector

    images = []

    def model(batch):  # what torchvision's model returns for one image
        images.append(batch[0])
        return [{"boxes": torch.tensor([[1.0, 2.0, 30.0, 40.0], [5.0, 5.0, 9.0, 9.0]]),
                 "labels": torch.tensor([COCO_CATEGORIES.index("bowl"), COCO_CATEGORIES.index("person")]),
                 "scores": torch.tensor([0.75, 0.25])}]

    detector = object.__new__(FasterRCNNDetector)  # no torchvision needed for the conversion
    detector.model, detector.categories, detector.min_score, detector.device = model, COCO_CATEGORIES, 0.5, "cpu"
    assert detector(np.full((64, 48, 3), 255, dtype=np.uint8)) == [Detection("bowl", (1.0, 2.0, 30.0, 40.0), 0.75)]
    assert tuple(images[0].shape) == (3, 64, 48) and float(images[0].max()) == 1.0  # CHW in [0, 1]


def test_faster_rcnn_without_torchvision_says_so(tmp_path):
    from narrated.detect.frcnn import FasterRCNNDetector

    if torchvision_available():
        with pytest.raises(FileNotFoundError):
            FasterRCNNDetector(tmp_path / "missing.pth")
    else:
        with pytest.raises(ImportError, match="torchvision"):
            FasterRCNNDetector(tmp_path / "missing.pth")
