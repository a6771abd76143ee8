"""Static set, pretraining, fine-tuning, resuming, determinism, the benchmark protocol and the rule."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from narrated.goals import INVERSE_RELATION
from narrated.reward.scenes import BoxExamples


def _synthetic_left_right(count: int, seed: int) -> BoxExamples:
    """Boxes on a line: the sentence says left or right, the subject box is to that side."""
    rng = np.random.default_rng(seed)
    relations = rng.choice(["left of", "right of"], size=count)
    centre = rng.uniform(40, 88, size=(count, 2))
    offset = rng.uniform(15, 30, size=count) * np.where(relations == "left of", -1, 1)
    subject = np.c_[centre[:, 0] + offset - 5, centre[:, 1] - 5, centre[:, 0] + offset + 5, centre[:, 1] + 5]
    obj = np.c_[centre - 6, centre + 6]
    return BoxExamples([f"the duck is {r} the box" for r in relations], subject.astype(np.float32),
                       obj.astype(np.float32), (128, 128), list(relations), np.ones(count, np.float32))


def test_training_beats_chance_on_an_easy_synthetic_set(tmp_path):
    from narrated.reward.detector import RewardDetector
    from narrated.reward.pretrain import Config, pretrain

    config = Config(out=tmp_path / "m", train=replace(Config.train, epochs=12), runs=None, progress=False)
    model, vocab, _, history = pretrain(config, static=_synthetic_left_right(400, 0))
    assert history[-1]["hinge"] < history[0]["hinge"]
    test = _synthetic_left_right(100, 1)
    flipped = replace(test, sentences=[f"the duck is {INVERSE_RELATION[r]} the box" for r in test.relations])
    detector = RewardDetector(model, vocab)
    right_scores, _ = detector.score_examples(test)
    wrong_scores, _ = detector.score_examples(flipped)
    assert (right_scores > wrong_scores).mean() > 0.8


def test_static_set_bias_model(static_set):
    from narrated.reward.static import BiasModel, build_static_set, preferred_relation
    from narrated.sim.assets import asset

    clean = build_static_set(30, seed=1, bias=BiasModel.from_strength(0.0))
    assert all(r in t.split("|") for r, t in zip(clean.relations, clean.true_relations, strict=True))
    assert preferred_relation(asset("duck"), asset("bowl")) == "in"
    assert preferred_relation(asset("duck"), asset("mug")) == preferred_relation(asset("duck"), asset("mug"))
    with pytest.raises(ValueError):
        BiasModel.from_strength(1.5)
    flipped = build_static_set(40, seed=2, bias=BiasModel(category_bias=0.0, left_right_flip=1.0, front_back_flip=0))
    for said, truth in zip(flipped.relations, flipped.true_relations, strict=True):
        if said in ("left of", "right of"):
            assert INVERSE_RELATION[said] in truth.split("|")


def test_same_seed_same_static_set():
    from narrated.reward.static import build_static_set

    first, second = build_static_set(8, seed=5), build_static_set(8, seed=5)
    assert first.sentences == second.sentences
    np.testing.assert_array_equal(first.subject_boxes, second.subject_boxes)


def test_pretraining_is_deterministic_and_resumes(tmp_path, static_set):
    from narrated.reward.checkpoint import load_checkpoint
    from narrated.reward.pretrain import Config, pretrain

    config = Config(out=tmp_path / "a", train=replace(Config.train, epochs=3), runs=None, progress=False)
    pretrain(config, static=static_set)
    pretrain(replace(config, out=tmp_path / "b", train=replace(config.train, epochs=1)), static=static_set)
    pretrain(replace(config, out=tmp_path / "b", resume=True), static=static_set)
    straight, _, _ = load_checkpoint(tmp_path / "a")
    resumed, _, record = load_checkpoint(tmp_path / "b")
    assert record["training"]["epochs_done"] == 3
    for (name, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=name)


def test_demonstration_examples_and_hard_negatives(nvd_dataset):
    from narrated.reward.pairs import demonstration_examples, hard_negative_pairs

    demos = demonstration_examples(nvd_dataset, k=2)
    assert demos.segments >= 4
    assert len(demos.positives) == len(demos.positive_segment) and len(demos.negatives) == len(demos.negative_segment)
    pairs = hard_negative_pairs(demos, with_size=True)
    assert pairs.positive.shape == pairs.negative.shape and pairs.positive.shape[1] == 14
    # the first frames of a demonstration show the pair elsewhere than its last frames
    assert np.abs(pairs.positive - pairs.negative).sum(axis=1).min() > 0


@pytest.mark.parametrize("negatives,init", [("hard", True), ("random", True), ("hard", False)])
def test_finetune_variants_lower_the_loss(tmp_path, nvd_dataset, tiny_checkpoint, negatives, init):
    from narrated.reward.finetune import Config, finetune

    config = Config(data=nvd_dataset, out=tmp_path / "f", init=tiny_checkpoint if init else None,
                    negatives=negatives, train=replace(Config.train, epochs=6), runs=None, progress=False)
    _, _, _, history = finetune(config)
    assert history[-1]["hinge"] < history[0]["hinge"]
    assert (tmp_path / "f" / "model.safetensors").is_file()


def test_random_negatives_need_a_static_set(tmp_path, nvd_dataset):
    from narrated.reward.finetune import Config, finetune

    with pytest.raises(ValueError, match="static"):
        finetune(Config(data=nvd_dataset, out=tmp_path / "f", init=None, negatives="random", runs=None,
                        progress=False))


def test_benchmark_images_are_balanced_and_the_rule_is_the_ceiling():
    from narrated.reward.evaluation import accuracy_by_relation, build_benchmark
    from narrated.reward.rule import rule_predictions

    small = build_benchmark(per_relation=6, seed=0, relations=("in", "left of"))
    assert len(small) == 12 and small.labels.sum() == 6
    assert set(accuracy_by_relation(rule_predictions(small), small)) == {"in", "left of", "avg"}
    bench = build_benchmark(per_relation=10, seed=0)  # every relation, half of each positive
    assert len(bench) == 60 and bench.labels.sum() == 30
    table = accuracy_by_relation(rule_predictions(bench), bench, average_over=tuple(dict.fromkeys(bench.relations)))
    # the ceiling row of Table 1 (0.98-1.00 there; 0.983 here, one "on" image of 10 missed)
    assert table["avg"] >= 0.95 and min(table.values()) >= 0.85, table


def test_visual_genome_loader(tmp_path):
    from narrated.reward.visual_genome import load_visual_genome, predicate_relation

    (tmp_path / "image_data.json").write_text(json.dumps([{"image_id": 1, "width": 200, "height": 100}]))
    box = {"x": 10, "y": 10, "w": 20, "h": 20}
    (tmp_path / "relationships.json").write_text(json.dumps([{"image_id": 1, "relationships": [
        {"predicate": "ON", "subject": {**box, "name": "cup"}, "object": {"x": 0, "y": 20, "w": 100, "h": 50,
                                                                         "names": ["table"]}},
        {"predicate": "to left of", "subject": {**box, "name": "cat"}, "object": {**box, "x": 100, "name": "dog"}},
        {"predicate": "wearing", "subject": {**box, "name": "man"}, "object": {**box, "name": "hat"}},
    ]}]))
    examples = load_visual_genome(tmp_path)
    assert examples.relations == ["on", "left of"]
    assert examples.sentences[0] == "cup on table"
    np.testing.assert_allclose(examples.subject_boxes[0], [6.4, 12.8, 19.2, 38.4], rtol=1e-5)
    assert predicate_relation("sitting on") == "on" and predicate_relation("near") is None
    with pytest.raises(FileNotFoundError):
        load_visual_genome(Path(tmp_path) / "missing")


def test_finetuning_from_a_checkpoint_is_deterministic(tmp_path, nvd_dataset, tiny_checkpoint):
    from narrated.reward.checkpoint import load_checkpoint
    from narrated.reward.finetune import Config, finetune

    config = Config(data=nvd_dataset, init=tiny_checkpoint, train=replace(Config.train, epochs=2), runs=None,
                    progress=False)
    torch.manual_seed(123)  # the global RNG state must not matter
    finetune(replace(config, out=tmp_path / "a"))
    torch.manual_seed(456)
    finetune(replace(config, out=tmp_path / "b"))
    first, _, _ = load_checkpoint(tmp_path / "a")
    second, _, _ = load_checkpoint(tmp_path / "b")
    for a, b in zip(first.state_dict().values(), second.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_narrated_negatives_come_from_excluding_relations_of_the_same_pair():
    from narrated.reward.pairs import DemonstrationExamples, narrated_negative_pairs

    relations = ["in", "left of", "behind", "right of"]
    pairs = ["duck/box", "duck/box", "duck/box", "ball/box"]
    # row i's subject box starts at x = 10 i, so a feature row tells which row it came from
    boxes = np.array([[10 * i + 1, 10, 10 * i + 5, 20] for i in range(4)], dtype=np.float32)
    rows = BoxExamples([f"s{i}" for i in range(4)], boxes, np.full((4, 4), [60, 60, 90, 90], np.float32),
                       (128, 128), relations, np.ones(4, np.float32), pairs=pairs)
    empty = rows.subset(np.zeros(4, dtype=bool))
    demos = DemonstrationExamples(rows, empty, np.arange(4), np.zeros(0, dtype=np.int64), 4, {})
    negative_pairs = narrated_negative_pairs(demos, with_size=True, per_positive=5)
    source = np.rint((negative_pairs.positive[:, 0] + 1) / 2 * 128 - 1).astype(int) // 10
    negative = np.rint((negative_pairs.negative[:, 0] + 1) / 2 * 128 - 1).astype(int) // 10
    found = sorted(zip(source.tolist(), negative.tolist(), strict=True))
    # "in" excludes left of and behind; left of excludes only in here (behind can hold with it, and
    # right of is another pair); behind excludes in; the other pair has no demonstration to draw from
    assert found == [(0, 1), (0, 2), (1, 0), (2, 0)]
    alone = narrated_negative_pairs(DemonstrationExamples(rows.subset([3]), empty, np.zeros(1, dtype=np.int64),
                                                          np.zeros(0, dtype=np.int64), 1, {}), with_size=True)
    assert len(alone) == 0 and alone.positive.shape == (0, 14)


def test_table_offset_undoes_the_perspective():
    from narrated.reward.rule import table_offset
    from narrated.sim.camera import Camera

    camera = Camera()

    def box(centre, width=0.04):
        front = np.array([*centre, 0.0]) - camera.forward * width / 2
        left, right = camera.world_to_pixel([front - camera.right * width / 2, front + camera.right * width / 2])
        bottom = float(left[1])
        return (float(left[0]), bottom - 8, float(right[0]), bottom)

    for offset in ([0.0, 0.08], [-0.1, 0.0], [0.06, -0.05]):
        reference = np.array([0.02, -0.03])
        subject = reference + offset[0] * camera.forward[:2] + offset[1] * camera.right[:2]
        r, f, width = table_offset(box(subject), box(reference), (camera.width, camera.height))
        assert abs(r - offset[1]) < 0.01 and abs(f - offset[0]) < 0.01 and abs(width - 0.04) < 0.005


def test_rule_robustness_finds_configurations_at_a_threshold():
    from narrated.reward.evaluation import UNDECIDABLE, rule_robustness
    from narrated.sim.camera import Camera
    from narrated.sim.relations import BodyState

    camera = Camera()

    def cube(x, y):
        return BodyState((x - 0.02, y - 0.02, 0.0), (x + 0.02, y + 0.02, 0.04), (x, y, 0.02))

    bowl = BodyState((-0.035, -0.035, 0.0), (0.035, 0.035, 0.03), (0.0, 0.0, 0.0), 0.0, (0.03, 0.03, 0.03, True))

    def robustness(subject, reference):
        return rule_robustness(subject, reference, camera.right, camera.forward)

    right = camera.right[:2]
    assert robustness(cube(*(0.08 * right)), cube(0, 0)) > UNDECIDABLE  # clearly right of
    assert robustness(cube(*(0.035 * right)), cube(0, 0)) < UNDECIDABLE  # 5 mm short of the 4 cm margin
    centred = BodyState((-0.01, -0.01, 0.005), (0.01, 0.01, 0.025), (0.0, 0.0, 0.015))
    on_the_wall = BodyState((0.02, -0.01, 0.005), (0.04, 0.01, 0.025), (0.03, 0.0, 0.015))
    assert robustness(centred, bowl) > UNDECIDABLE and robustness(on_the_wall, bowl) < UNDECIDABLE


def test_later_negative_frames_stay_in_the_first_half():
    from narrated.demos.segment import Segment
    from narrated.reward.pairs import later_negative_frames

    frames = tuple(range(10, 40))
    seg = Segment("put the duck in the box", 10, 40, frames, frames[:3], frames[-3:], 1.0, 4.0)
    later = later_negative_frames(seg, 4)
    assert len(later) == 4 and min(later) >= 13 and max(later) < 25
    assert later_negative_frames(seg, 0) == ()


def _row_demos(relations, pairs):
    """Demonstrations of one last frame each; row i's subject box starts at x = 10 i (readable from features)."""
    from narrated.reward.pairs import DemonstrationExamples

    count = len(relations)
    boxes = np.array([[10 * i + 1, 10, 10 * i + 5, 20] for i in range(count)], dtype=np.float32)
    rows = BoxExamples([f"the duck is {r} the box" for r in relations], boxes,
                       np.full((count, 4), [60, 60, 90, 90], np.float32), (128, 128), list(relations),
                       np.ones(count, np.float32), pairs=list(pairs))
    empty = rows.subset(np.zeros(count, dtype=bool))
    return DemonstrationExamples(rows, empty, np.arange(count), np.zeros(0, dtype=np.int64), count, {})


def _row_of(features: np.ndarray) -> np.ndarray:
    return np.rint((features[:, 0] + 1) / 2 * 128 - 1).astype(int) // 10


def test_mined_negatives_are_the_highest_scored_excluded_frames_of_the_same_kind_of_reference():
    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.pairs import EXCLUSIVE, PairSet, mined_negative_sampler
    from narrated.reward.vocab import Vocabulary

    relations = ["in", "behind", "left of", "behind", "on", "behind"]
    pairs = ["red duck/blue box", "red ball/green box", "cube/yellow box", "duck/bowl", "mug/yellow box", "lego/box"]
    demos = _row_demos(relations, pairs)
    vocab = Vocabulary.build(demos.positives.sentences)
    torch.manual_seed(0)
    model = RelationModule(ModelConfig(len(vocab), relative=True)).eval()
    empty = PairSet([], np.zeros(0, dtype=np.int64), np.zeros((0, 14), np.float32), np.zeros((0, 14), np.float32))
    mined = mined_negative_sampler(demos, True, model, vocab, empty, per_positive=2)(np.random.default_rng(0))
    found = sorted(zip(_row_of(mined.positive).tolist(), _row_of(mined.negative).tolist(), strict=True))
    for source, negative in found:
        assert relations[negative] in EXCLUSIVE[relations[source]]
        kind = pairs[negative].split("/")[1].split()[-1]
        assert kind == pairs[source].split("/")[1].split()[-1]  # a box for a box, never the bowl
    # "in" (row 0) has three candidates of kind "box" (rows 1, 2, 5: behind, left of, behind; row 4 is
    # "on", also excluded) -- the two it scores highest are kept
    candidates = [1, 2, 4, 5]
    from narrated.reward.train import example_features

    features = torch.from_numpy(example_features(demos.positives, True))
    ids, lengths = vocab.encode([demos.positives.sentences[0]])
    with torch.no_grad():
        relation, _ = model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))
        scores = model.score_embedded(relation[0], features[candidates, :7], features[candidates, 7:]).numpy()
    best = sorted(np.array(candidates)[np.argsort(-scores)[:2]].tolist())
    assert sorted(n for s, n in found if s == 0) == best
    assert all(n != 3 for _, n in found)


def test_shifted_sampler_moves_both_boxes_together():
    from narrated.reward.model import relative_features
    from narrated.reward.pairs import PairSet, fixed_sampler, shifted_sampler
    from narrated.reward.train import example_features

    demos = _row_demos(["in", "behind", "left of"], ["a/box", "b/box", "c/box"])
    features = example_features(demos.positives, True)
    pairs = PairSet(["s"], np.zeros(3, dtype=np.int64), features, features[::-1].copy())
    moved = shifted_sampler(fixed_sampler(pairs), max_shift=0.2, max_zoom=0.0)(np.random.default_rng(0))
    assert not np.allclose(moved.positive, pairs.positive)
    before = relative_features(torch.from_numpy(pairs.positive[:, :7]), torch.from_numpy(pairs.positive[:, 7:]))
    after = relative_features(torch.from_numpy(moved.positive[:, :7]), torch.from_numpy(moved.positive[:, 7:]))
    torch.testing.assert_close(before, after, atol=1e-5, rtol=1e-5)  # a shift changes no relation's evidence
    np.testing.assert_allclose(moved.positive[:, 4:7], pairs.positive[:, 4:7])  # area, width, height kept
    zoomed = shifted_sampler(fixed_sampler(pairs), max_shift=0.0, max_zoom=0.2)(np.random.default_rng(0))
    ratio = zoomed.positive[:, 5] / pairs.positive[:, 5]
    np.testing.assert_allclose(zoomed.positive[:, 12] / pairs.positive[:, 12], ratio, rtol=1e-5)  # same zoom
    assert shifted_sampler(fixed_sampler(pairs), 0.0, 0.0)(np.random.default_rng(0)) is pairs
