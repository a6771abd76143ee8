"""The public `RewardDetector` API, on the shipped default checkpoint and a tiny trained one."""

from __future__ import annotations

import numpy as np
import pytest

from narrated.detect import Detection
from narrated.language import ParseError
from narrated.reward.detector import DEFAULT_CHECKPOINT, ObjectNotFoundError, RewardDetector
from narrated.reward.features import BoxError

SENTENCE = "the duck is in the red box"
SUBJECT, OBJECT = (60, 60, 70, 70), (55, 55, 80, 78)


@pytest.fixture(scope="module")
def detector(tiny_checkpoint):
    return RewardDetector.load(tiny_checkpoint)


#: The shipped detector measured 0.986 (seen) and 0.972 (unseen) on these 72 + 72 renders (seed 7, never
#: trained or tuned on); random weights score 0.44-0.54. The bars sit between, far from both.
HELD_OUT_SEED, PER_RELATION, SPLIT_BAR, RELATION_BAR = 7, 12, 0.9, 0.75


@pytest.fixture(scope="module")
def held_out():
    from narrated.reward.evaluation import build_benchmark

    return {split: build_benchmark(PER_RELATION, HELD_OUT_SEED, split) for split in ("seen", "unseen")}


def _accuracy(det, examples) -> dict[str, float]:
    from narrated.reward.evaluation import accuracy_by_relation

    scores, thresholds = det.score_examples(examples)
    return accuracy_by_relation(scores > thresholds, examples, average_over=tuple(dict.fromkeys(examples.relations)))


def test_default_checkpoint_loads_and_scores():
    assert (DEFAULT_CHECKPOINT / "config.json").is_file()
    det = RewardDetector.load()
    score = det.score_boxes(SENTENCE, subject_box=SUBJECT, object_box=OBJECT, image_size=(128, 128))
    assert score > det.threshold(SENTENCE)  # the duck's box lies inside the box's
    assert det.reward_boxes(SENTENCE, SUBJECT, OBJECT, (128, 128)) is True
    assert det.reward_boxes(SENTENCE, (90, 60, 100, 70), OBJECT, (128, 128)) is False  # right of it


@pytest.mark.parametrize("split", ["seen", "unseen"])
def test_default_checkpoint_is_accurate_on_held_out_renders(held_out, split):
    table = _accuracy(RewardDetector.load(), held_out[split])
    assert len(held_out[split]) == 6 * PER_RELATION
    assert table["avg"] >= SPLIT_BAR, table
    assert min(v for k, v in table.items() if k != "avg") >= RELATION_BAR, table


@pytest.mark.parametrize("init", [0, 1, 2])
def test_random_weights_fail_that_bar(held_out, init):
    import torch

    from narrated.reward.model import RelationModule

    shipped = RewardDetector.load()
    torch.manual_seed(init)
    untrained = RewardDetector(RelationModule(shipped.model.config), shipped.vocab)
    assert max(_accuracy(untrained, held_out[split])["avg"] for split in held_out) < SPLIT_BAR - 0.2


def test_batch_matches_single_scores(detector):
    rng = np.random.default_rng(0)
    corners = rng.uniform(0, 100, size=(16, 2))
    subjects = np.c_[corners, corners + rng.uniform(4, 20, size=(16, 2))]
    batch = detector.score_boxes_batch(SENTENCE, subjects, OBJECT, (128, 128))
    single = [detector.score_boxes(SENTENCE, s, OBJECT, (128, 128)) for s in subjects]
    assert batch.shape == (16,)
    np.testing.assert_allclose(batch, single, rtol=1e-5, atol=1e-6)
    rewards = detector.reward_boxes_batch(SENTENCE, subjects, OBJECT, (128, 128))
    np.testing.assert_array_equal(rewards, batch > detector.threshold(SENTENCE))


def test_attention_covers_the_words(detector):
    weights = detector.attention("could you put the orange behind the bowl")
    assert [w for w, _ in weights][:3] == ["could", "you", "put"]
    assert sum(v for _, v in weights) == pytest.approx(1.0, abs=1e-5)


def test_score_a_rendered_view(detector):
    from narrated.sim import TabletopScene

    with TabletopScene(with_robot=False) as scene:
        box = scene.add_object("box", (0.0, 0.0), color="red")
        duck = scene.add_object("duck", (0.0, -0.1), color="yellow")
        view = scene.render()
        sentence = "the yellow duck is left of the red box"
        score = detector.score(view, sentence)  # the render's own boxes of the duck and the box, scored
        assert score == pytest.approx(detector.score_boxes(sentence, view.boxes[duck], view.boxes[box], (128, 128)))
        assert detector.reward(view, sentence) == (score > detector.threshold(sentence))
        with pytest.raises(ObjectNotFoundError, match="mug"):
            detector.score(view, "the mug is left of the red box")
        with pytest.raises(ObjectNotFoundError):
            detector.score(view, "the duck is left of the blue box")


def test_detections_in_place_of_a_view(detector):
    detections = [Detection("yellow duck", SUBJECT), Detection("red box", OBJECT)]
    assert detector.score(detections, SENTENCE, image_size=(128, 128)) == pytest.approx(
        detector.score_boxes(SENTENCE, SUBJECT, OBJECT, (128, 128)))
    low = [Detection("yellow duck", SUBJECT, score=0.1), Detection("red box", OBJECT)]
    with pytest.raises(ObjectNotFoundError):
        detector.score(low, SENTENCE, image_size=(128, 128))


@pytest.mark.parametrize("sentence", ["", "   ", "hello there", "the duck is under the box"])
def test_bad_sentences_raise(detector, sentence):
    with pytest.raises(ParseError):
        detector.score_boxes(sentence, SUBJECT, OBJECT, (128, 128))


@pytest.mark.parametrize("box", [(5, 5, 5, 9), (np.nan, 1, 2, 3), (100, 100, 140, 120)])
def test_bad_boxes_raise(detector, box):
    with pytest.raises(BoxError):
        detector.score_boxes(SENTENCE, box, OBJECT, (128, 128))


def test_save_load_same_scores(detector, tmp_path):
    detector.save(tmp_path / "copy")
    again = RewardDetector.load(tmp_path / "copy")
    assert again.score_boxes(SENTENCE, SUBJECT, OBJECT, (128, 128)) == detector.score_boxes(
        SENTENCE, SUBJECT, OBJECT, (128, 128))
