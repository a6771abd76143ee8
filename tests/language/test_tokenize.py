"""The project's one tokenizer."""

from __future__ import annotations

from narrated.language import tokenize
from narrated.language.tokenize import tokenize_with_offsets


def test_lowercase_words_without_punctuation():
    assert tokenize("Okay, now I'm putting the Coca-Cola can on the book.") == [
        "okay", "now", "i", "'m", "putting", "the", "coca", "cola", "can", "on", "the", "book",
    ]  # fmt: skip


def test_clitics_and_curly_apostrophes():
    assert tokenize("Let’s see: the mug's going, don't drop it, can't stop") == [
        "let", "'s", "see", "the", "mug", "'s", "going", "do", "n't", "drop", "it", "can", "n't", "stop",
    ]  # fmt: skip


def test_empty_and_punctuation_only():
    assert tokenize("") == []
    assert tokenize("... ?! --") == []


def test_offsets_point_into_the_sentence():
    sentence = "Put the RED cube, um, into the box!"
    for token, start, end in tokenize_with_offsets(sentence):
        assert sentence[start:end].lower() == token


def test_digits_and_non_ascii_letters_are_words():
    assert tokenize("Put 2 cubes in the Schüssel") == ["put", "2", "cubes", "in", "the", "schüssel"]
