"""The one tokenizer of the project: lowercase words, punctuation dropped, clitics split off.

The parser's token spans, the reward module's BiLSTM vocabulary and the ASR word error rate all count
words with `tokenize`, so that "Coca-Cola can." and "coca cola can" are the same three words everywhere.
Clitics are separate tokens, as in the Penn Treebank: "I'm" is ``["i", "'m"]``, "don't" is
``["do", "n't"]``, "the mug's" is ``["the", "mug", "'s"]``.
"""

from __future__ import annotations

import re
import unicodedata

# A word is a run of letters or digits, with inner apostrophes kept ("i'm", "o'clock"); hyphens and all
# other punctuation separate words.
_WORD = re.compile(r"[^\W_]+(?:'[^\W_]+)*")
_APOSTROPHES = str.maketrans({"\u2019": "'", "\u2018": "'", "\u02bc": "'", "`": "'"})
_CLITICS = ("'s", "'re", "'m", "'ll", "'ve", "'d")
_NEGATED = {"ca": "can", "wo": "will", "sha": "shall"}  # "can't" → "can", "n't"


def _normalise(sentence: str) -> str:
    return unicodedata.normalize("NFKC", sentence).translate(_APOSTROPHES).lower()


def _split_clitic(word: str, start: int) -> list[tuple[str, int, int]]:
    end = start + len(word)
    if word.endswith("n't") and len(word) > 3:
        stem = word[:-3]
        return [(_NEGATED.get(stem, stem), start, end - 3), ("n't", end - 3, end)]
    for clitic in _CLITICS:
        if word.endswith(clitic) and len(word) > len(clitic):
            cut = end - len(clitic)
            return [(word[: -len(clitic)], start, cut), (clitic, cut, end)]
    return [(word, start, end)]


def tokenize_with_offsets(sentence: str) -> list[tuple[str, int, int]]:
    """Tokens of `sentence` with their character offsets.

    Args:
        sentence: any text.

    Returns:
        ``(token, start, end)`` triples; ``sentence[start:end]`` is the token's text before lowercasing
        (for "can't", the token "can" covers "ca"). Offsets are exact for text already in NFKC form (plain
        ASCII always is).
    """
    tokens = []
    for match in _WORD.finditer(_normalise(sentence)):
        word = match.group()
        tokens += _split_clitic(word, match.start()) if "'" in word else [(word, match.start(), match.end())]
    return tokens


def tokenize(sentence: str) -> list[str]:
    """Split a sentence into lowercase words, dropping punctuation and splitting off clitics.

    Args:
        sentence: any text, e.g. ``"Okay, now I'm putting the Coca-Cola can on the book."``.

    Returns:
        The words, e.g. ``["okay", "now", "i", "'m", "putting", "the", "coca", "cola", "can", "on", "the",
        "book"]``.
    """
    return [token for token, _, _ in tokenize_with_offsets(sentence)]


_CLAUSE_PUNCTUATION = frozenset(",;:.!?()")


def clause_breaks(sentence: str) -> list[bool]:
    """For each token of `tokenize(sentence)`, whether punctuation that can end a clause (, ; : . ! ?)
    stands between it and the token before.

    Args:
        sentence: any text, e.g. ``"pick up the knife, rinse it, and put it in the drawer"``.

    Returns:
        One flag per token; the first token's is False.
    """
    text = _normalise(sentence)
    tokens = tokenize_with_offsets(sentence)
    breaks = [False] * len(tokens)
    for k in range(1, len(tokens)):
        between = text[tokens[k - 1][2] : tokens[k][1]]
        breaks[k] = any(character in _CLAUSE_PUNCTUATION for character in between)
    return breaks
