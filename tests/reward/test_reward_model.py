"""Features, vocabulary, relation module, checkpoints."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from narrated.reward.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from narrated.reward.features import BoxError, spatial_features
from narrated.reward.model import ModelConfig, RelationModule
from narrated.reward.vocab import Vocabulary


def test_spatial_features_shape_and_range():
    features = spatial_features([[0, 0, 128, 128], [32, 64, 48, 96]], (128, 128))
    assert features.shape == (2, 7)
    np.testing.assert_allclose(features[0], [-1, -1, 1, 1, 1, 2, 2])
    assert spatial_features([1, 2, 3, 4], (10, 10), with_size=False).shape == (1, 5)


@pytest.mark.parametrize(
    "box", [[0, 0, 0, 10], [5, 5, 4, 9], [math.nan, 0, 3, 3], [-10, 0, 5, 5], [0, 0, 200, 5]]
)
def test_bad_boxes_raise(box):
    with pytest.raises(BoxError):
        spatial_features([box], (128, 128))


def test_clip_keeps_boxes_partly_outside():
    assert spatial_features([[-10, 0, 5, 5]], (128, 128), clip=True)[0, 0] == -1
    with pytest.raises(BoxError):
        spatial_features([[-10, 0, -5, 5]], (128, 128), clip=True)


def test_vocabulary_unknown_words_and_empty_sentence():
    vocab = Vocabulary.build(["the duck is in the box"])
    ids, lengths = vocab.encode(["the duck", "the zebra is in the box"])
    assert ids.shape == (2, 6) and lengths.tolist() == [2, 6]
    assert ids[1, 1] == 1  # zebra -> UNK
    with pytest.raises(ValueError, match="no words"):
        vocab.encode(["  ,  "])
    assert Vocabulary.from_json(vocab.to_json()).words == vocab.words


def _model(seed=0, vocab_size=20):
    torch.manual_seed(seed)
    return RelationModule(ModelConfig(vocab_size)).eval()


def test_padding_does_not_change_the_embedding():
    model = _model()
    short = torch.tensor([[3, 4, 5]])
    padded = torch.tensor([[3, 4, 5, 0, 0], [6, 7, 8, 9, 10]])
    alone, weights = model.encode(short, torch.tensor([3]))
    batched, batched_weights = model.encode(padded, torch.tensor([3, 5]))
    torch.testing.assert_close(alone[0], batched[0])
    torch.testing.assert_close(weights.sum(1), torch.ones(1))
    assert batched_weights[0, 3:].abs().sum() == 0


def test_forward_shapes():
    model = _model()
    ids, lengths = torch.tensor([[2, 3], [4, 0]]), torch.tensor([2, 1])
    scores, thresholds = model(ids, lengths, torch.zeros(2, 7), torch.zeros(2, 7))
    assert scores.shape == (2,) and thresholds.shape == (2,)


def test_save_load_gives_identical_outputs(tmp_path):
    model, vocab = _model(), Vocabulary([f"w{i}" for i in range(18)])
    save_checkpoint(tmp_path / "c", model, vocab, {"note": "test"})
    loaded, loaded_vocab, config = load_checkpoint(tmp_path / "c")
    args = (torch.tensor([[2, 3, 4]]), torch.tensor([3]), torch.rand(1, 7), torch.rand(1, 7))
    torch.testing.assert_close(model(*args), loaded(*args))
    assert loaded_vocab.words == vocab.words and config["training"]["note"] == "test"


def test_checkpoint_errors(tmp_path):
    folder = tmp_path / "c"
    save_checkpoint(folder, _model(), Vocabulary([f"w{i}" for i in range(18)]))
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(tmp_path / "nothing")
    data = bytearray((folder / "model.safetensors").read_bytes())
    data[-1] ^= 0xFF
    (folder / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_checkpoint(folder)
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps(config | {"format_version": 99}))
    with pytest.raises(CheckpointError, match="version 99"):
        load_checkpoint(folder)


def test_relative_features_describe_the_pair():
    from narrated.reward.model import RELATIVE_FEATURES, relative_features

    size = (128, 128)
    obj = spatial_features([[40, 40, 80, 80]], size)
    left = spatial_features([[10, 50, 20, 60]], size)
    inside = spatial_features([[50, 50, 60, 60]], size)
    features = relative_features(torch.from_numpy(np.r_[left, inside, obj]), torch.from_numpy(np.r_[obj, obj, obj]))
    assert features.shape == (3, RELATIVE_FEATURES)
    assert features[0, 0] < 0 and features[0, 8] == 0  # to the left, no overlap
    assert features[1, 8] == pytest.approx(1.0) and features[1, 9] == pytest.approx(100 / 1600)  # inside
    assert features[2, :6].abs().sum() == 0 and features[2, 8] == pytest.approx(1.0)  # the same box


def test_relative_model_saves_and_loads(tmp_path):
    torch.manual_seed(0)
    model = RelationModule(ModelConfig(20, relative=True)).eval()
    save_checkpoint(tmp_path / "c", model, Vocabulary([f"w{i}" for i in range(18)]), {})
    loaded, _, _ = load_checkpoint(tmp_path / "c")
    assert loaded.config.relative
    args = (torch.tensor([[2, 3, 4]]), torch.tensor([3]), torch.rand(1, 7), torch.rand(1, 7))
    torch.testing.assert_close(model(*args), loaded(*args))


def test_containment_features_saturate_away_from_the_object():
    from narrated.reward.model import CONTAINMENT_FEATURES, containment_features

    size = (128, 128)
    obj = spatial_features([[40, 60, 80, 75]], size)
    inside = spatial_features([[52, 61, 64, 74]], size)
    above_near = spatial_features([[52, 40, 64, 56]], size)
    above_far = spatial_features([[52, 10, 64, 26]], size)
    above_farther = spatial_features([[52, 0, 64, 16]], size)
    subjects = torch.from_numpy(np.r_[inside, above_near, above_far, above_farther])
    features = containment_features(subjects, torch.from_numpy(np.repeat(obj, 4, axis=0)))
    assert features.shape == (4, CONTAINMENT_FEATURES)
    assert features[0, 0] == pytest.approx(1.0) and features[0, 1] == pytest.approx(1.0)  # fully inside
    assert features[0, 2] == 0 and features[0, 3] > 0 and features[0, 4] > 0
    assert features[1, 1] == 0 and 0 < features[1, 2] < features[2, 2]  # above: the gap grows ...
    torch.testing.assert_close(features[2], features[3])  # ... and saturates: far and farther look alike
    assert features[:, 4].min() >= -1 and features[:, 2].max() <= 2


def test_containment_model_saves_and_loads_and_old_configs_load_without_it(tmp_path):
    torch.manual_seed(0)
    model = RelationModule(ModelConfig(20, relative=True, containment=True)).eval()
    save_checkpoint(tmp_path / "c", model, Vocabulary([f"w{i}" for i in range(18)]), {})
    loaded, _, _ = load_checkpoint(tmp_path / "c")
    assert loaded.config.containment
    args = (torch.tensor([[2, 3, 4]]), torch.tensor([3]), torch.rand(1, 7), torch.rand(1, 7))
    torch.testing.assert_close(model(*args), loaded(*args))
    config = ModelConfig(20, relative=True).to_dict()
    del config["containment"]
    assert not ModelConfig(**config).containment
