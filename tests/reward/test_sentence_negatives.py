"""Negatives that change the sentence, not the frame, and the relation module's fixed word vectors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from narrated.reward.scenes import BoxExamples


@pytest.mark.parametrize("utterance,relation,other,expected", [
    ("I am putting the orange into the blue bowl", "in", "on", ["I am putting the orange onto the blue bowl"]),
    ("okay, now the duck is inside of the red box", "in", "behind",
     ["okay, now the duck is behind the red box", "okay, now the duck is in back of the red box"]),
    ("the ball ends up in front of the tray", "in front of", "behind",
     ["the ball ends up behind the tray", "the ball ends up in back of the tray"]),
])
def test_a_counterfactual_sentence_changes_only_the_relation_phrase(utterance, relation, other, expected):
    from narrated.reward.pairs import counterfactual_sentence

    for seed in range(4):
        assert counterfactual_sentence(utterance, relation, other, np.random.default_rng(seed)) in expected


def test_a_counterfactual_sentence_needs_the_relation_phrase():
    from narrated.reward.pairs import counterfactual_sentence

    rng = np.random.default_rng(0)
    assert counterfactual_sentence("the duck is left of the box", "in", "on", rng) is None
    # "in" is not found inside "inside" or "behind" words of another phrase
    reworded = counterfactual_sentence("put the duck inside the tin box", "in", "on", rng)
    assert reworded in ("put the duck on the tin box", "put the duck on top of the tin box")


def _demos(relations: list[str], sentences: list[str]):
    from narrated.reward.pairs import DemonstrationExamples

    n = len(relations)
    boxes = np.array([[10 * i + 1, 10, 10 * i + 5, 20] for i in range(n)], dtype=np.float32)
    rows = BoxExamples(sentences, boxes, np.full((n, 4), [60, 60, 90, 90], np.float32), (128, 128), relations,
                       np.ones(n, np.float32), pairs=["duck/box"] * n)
    empty = rows.subset(np.zeros(n, dtype=bool))
    return DemonstrationExamples(rows, empty, np.arange(n), np.zeros(0, dtype=np.int64), n, {})


def test_sentence_negatives_pair_a_frame_with_an_excluded_relation_of_its_own_utterance():
    from narrated.language import parse_goal
    from narrated.reward.pairs import EXCLUSIVE, concatenate_pairs, narrated_negative_pairs, sentence_negative_pairs

    demos = _demos(["in", "left of"], ["I am putting the duck in the box", "the duck is now left of the box"])
    pairs = sentence_negative_pairs(demos, with_size=True, per_positive=2, seed=0)
    assert len(pairs) == 4
    np.testing.assert_array_equal(pairs.positive, pairs.negative)  # the same frame on both sides
    for true, false in zip(pairs.sentence_index, pairs.negative_sentence_index, strict=True):
        truth, counterfactual = parse_goal(pairs.sentences[true]), parse_goal(pairs.sentences[false])
        assert counterfactual.relation in EXCLUSIVE[truth.relation]
        assert (counterfactual.subject, counterfactual.object) == (truth.subject, truth.object)
    # concatenated with pairs of one sentence, each keeps the sentences it is scored with
    both = concatenate_pairs(narrated_negative_pairs(demos, with_size=True), pairs)
    crossed = both.negative_sentences()
    plain = len(both) - len(pairs)
    np.testing.assert_array_equal(crossed[:plain], both.sentence_index[:plain])
    assert [both.sentences[i] for i in crossed[plain:]] == [pairs.sentences[i] for i in pairs.negative_sentence_index]


def test_training_on_sentence_negatives_ranks_the_true_sentence_above_its_counterfactual():
    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.pairs import fixed_sampler, sentence_negative_pairs
    from narrated.reward.train import TrainSettings, pair_loss, train
    from narrated.reward.vocab import Vocabulary

    sentences = ["I am putting the duck in the box", "now I put the duck on the box"]
    demos = _demos(["in", "on"] * 4, sentences * 4)
    pairs = sentence_negative_pairs(demos, with_size=True, per_positive=1, seed=0)
    vocab = Vocabulary.build(pairs.sentences)
    torch.manual_seed(0)
    model = RelationModule(ModelConfig(len(vocab), relative=True))
    index = np.arange(len(pairs))
    before = pair_loss(model, vocab, pairs, index, margin=1.0)[1]["hinge"]
    train(model, vocab, fixed_sampler(pairs), TrainSettings(epochs=60, batch_size=8, lr=1e-2), progress=False)
    with torch.no_grad():
        after = pair_loss(model, vocab, pairs, index, margin=1.0)[1]
    assert after["hinge"] < before and after["pair_accuracy"] == 1.0


def test_word_vectors_are_fixed_saved_and_given_to_every_word(tmp_path):
    pytest.importorskip("sentence_transformers")
    from narrated.detect.matching import embeddings_available
    from narrated.reward.checkpoint import load_checkpoint, save_checkpoint
    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.vocab import Vocabulary
    from narrated.reward.word_vectors import WORD_VECTOR_SIZE, word_vectors

    if not embeddings_available():
        pytest.skip("the embeddings extra is not installed")
    vocab = Vocabulary(["bowl", "basket", "book", "in"])
    vectors = word_vectors(vocab.words)
    assert vectors.shape == (6, WORD_VECTOR_SIZE) and not vectors[:2].any()  # PAD and UNK
    bowl, basket, book = vectors[2], vectors[3], vectors[4]
    assert bowl @ basket > book @ basket  # a container's name is nearer another container's
    model = RelationModule(ModelConfig(len(vocab), word_vectors=WORD_VECTOR_SIZE))
    model.set_word_vectors(torch.from_numpy(vectors))
    assert "word_vectors" not in dict(model.named_parameters())  # fixed, never trained
    with pytest.raises(ValueError, match="word vectors must be"):
        model.set_word_vectors(torch.zeros(3, WORD_VECTOR_SIZE))
    save_checkpoint(tmp_path / "ck", model, vocab, {})
    loaded, _, _ = load_checkpoint(tmp_path / "ck")
    torch.testing.assert_close(loaded.word_vectors, torch.from_numpy(vectors))
    ids, lengths = vocab.encode(["in the basket"])
    model.eval()
    loaded.eval()
    torch.testing.assert_close(loaded.encode(torch.from_numpy(ids), torch.from_numpy(lengths))[0],
                               model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))[0])


def test_finetune_with_word_vectors_and_sentence_negatives(tmp_path, nvd_dataset):
    pytest.importorskip("sentence_transformers")
    from narrated.config.relation_training import RelationShape
    from narrated.reward.finetune import Config, finetune

    config = Config(data=nvd_dataset, out=tmp_path / "f", init=None, sentence_negatives=2, progress_epochs=0,
                    model=RelationShape(word_vectors=True), train=replace(Config.train, epochs=3), runs=None,
                    progress=False)
    model, vocab, _, history = finetune(config)
    assert model.config.word_vectors and history[-1]["hinge"] < history[0]["hinge"]
    assert float(model.word_vectors[vocab.index["basket"]].norm()) == pytest.approx(1.0, abs=1e-4)


def test_a_detector_with_word_vectors_gives_an_unknown_word_its_vector():
    pytest.importorskip("sentence_transformers")
    from narrated.detect.matching import embeddings_available
    from narrated.reward.detector import RewardDetector
    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.vocab import Vocabulary
    from narrated.reward.word_vectors import WORD_VECTOR_SIZE, word_vectors

    if not embeddings_available():
        pytest.skip("the embeddings extra is not installed")
    vocab = Vocabulary(["the", "duck", "is", "in", "box"])
    torch.manual_seed(0)
    model = RelationModule(ModelConfig(len(vocab), word_vectors=WORD_VECTOR_SIZE))
    model.set_word_vectors(torch.from_numpy(word_vectors(vocab.words)))
    model.eval()
    ids, lengths = vocab.encode(["the duck is in the crate"])  # "crate" read as the unknown word
    with torch.no_grad():
        as_unknown = model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))[0][0].numpy()
    detector = RewardDetector(model, vocab)
    crate = detector.relation_embedding("the duck is in the crate")
    assert "crate" in vocab and model.config.vocab_size == len(vocab) == 8
    assert float(model.word_vectors[vocab.index["crate"]].norm()) == pytest.approx(1.0, abs=1e-4)
    assert not np.allclose(crate, as_unknown)  # the new word is read by its vector, not as UNK
    box = detector.relation_embedding("the duck is in the box")  # known words are read as before
    fresh = RewardDetector(model, vocab).relation_embedding("the duck is in the box")
    np.testing.assert_allclose(box, fresh)
