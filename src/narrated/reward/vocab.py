"""The word vocabulary of the relation module's BiLSTM: `tokenize` words, unknown words -> UNK."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence

import numpy as np

from narrated.language.tokenize import tokenize

PAD, UNK = "<pad>", "<unk>"


class Vocabulary:
    """Words to ids; id 0 is padding, id 1 the unknown word.

    Args:
        words: the known words, in id order after PAD and UNK (duplicates and specials are skipped).
    """

    def __init__(self, words: Iterable[str] = ()) -> None:
        self.words: list[str] = [PAD, UNK]
        self.index: dict[str, int] = {PAD: 0, UNK: 1}
        self.add(words)

    @classmethod
    def build(cls, sentences: Iterable[str], min_count: int = 1, extra: Iterable[str] = ()) -> Vocabulary:
        """A vocabulary of the words seen at least `min_count` times in `sentences`, plus `extra` words."""
        counts = Counter(word for sentence in sentences for word in tokenize(sentence))
        frequent = sorted(word for word, count in counts.items() if count >= min_count)
        return cls([*frequent, *sorted(set(extra) - set(frequent))])

    def add(self, words: Iterable[str]) -> list[str]:
        """Add words not yet known (in the given order); return those added."""
        added = []
        for word in words:
            if word not in self.index:
                self.index[word] = len(self.words)
                self.words.append(word)
                added.append(word)
        return added

    def __len__(self) -> int:
        return len(self.words)

    def __contains__(self, word: str) -> bool:
        return word in self.index

    def ids(self, sentence: str) -> list[int]:
        """Word ids of one sentence (UNK for unknown words)."""
        return [self.index.get(word, 1) for word in tokenize(sentence)]

    def encode(self, sentences: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Padded ids (B, T) int64 and lengths (B,) of a batch of sentences.

        Raises:
            ValueError: a sentence has no words.
        """
        rows = [self.ids(sentence) for sentence in sentences]
        for sentence, row in zip(sentences, rows, strict=True):
            if not row:
                raise ValueError(f"the sentence {sentence!r} has no words")
        longest = max(len(row) for row in rows)
        ids = np.zeros((len(rows), longest), dtype=np.int64)
        for i, row in enumerate(rows):
            ids[i, : len(row)] = row
        return ids, np.array([len(row) for row in rows], dtype=np.int64)

    def to_json(self) -> list[str]:
        return list(self.words)

    @classmethod
    def from_json(cls, words: list[str]) -> Vocabulary:
        if words[:2] != [PAD, UNK]:
            raise ValueError("a vocabulary file must start with the padding and unknown tokens")
        return cls(words[2:])
