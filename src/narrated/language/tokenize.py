"""The one tokenizer of the project: lowercase words, punctuation dropped.

The parser's token spans, the reward module's BiLSTM vocabulary and the ASR word error rate all count
words with `tokenize`, so that "Coca-Cola can." and "coca cola can" are the same three words everywhere.
"""

from __future__ import annotations

import re
import unicodedata

# A word is a run of letters or digits, with inner apostrophes kept ("i'm", "let's", "don't").
# Hyphens and all other punctuation separate words.
_WORD = re.compile(r"[^\W_]+(?:'[^\W_]+)*")
_APOSTROPHES = str.maketrans({"\u2019": "'", "\u2018": "'", "\u02bc": "'", "`": "'"})


def _normalise(sentence: str) -> str:
    return unicodedata.normalize("NFKC", sentence).translate(_APOSTROPHES).lower()


def tokenize_with_offsets(sentence: str) -> list[tuple[str, int, int]]:
    """Tokens of `sentence` with their character offsets.

    Args:
        sentence: any text.

    Returns:
        ``(token, start, end)`` triples; ``sentence[start:end]`` is the token's text before lowercasing.
        Offsets are exact for text already in NFKC form (plain ASCII always is).
    """
    return [(match.group(), match.start(), match.end()) for match in _WORD.finditer(_normalise(sentence))]


def tokenize(sentence: str) -> list[str]:
    """Split a sentence into lowercase words, dropping punctuation.

    Args:
        sentence: any text, e.g. ``"Okay, now I'm putting the Coca-Cola can on the book."``.

    Returns:
        The words, e.g. ``["okay", "now", "i'm", "putting", "the", "coca", "cola", "can", "on", "the",
        "book"]``.
    """
    return _WORD.findall(_normalise(sentence))
