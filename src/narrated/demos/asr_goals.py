"""Goals that survive speech recognition: vocabulary-biased decoding, lexicon correction, and dropping
utterances whose goal is uncertain.

A single misheard word loses a demonstration's label: tiny.en hears "left of" as "left on", "tangerine"
as "tenderine", "lego" as "leg". Three steps, each measured in ``benchmarks/asr_accuracy.py``:

1. **Bias the decoder** toward the scene's vocabulary: `decoder_hints` gives faster-whisper a prompt and
   hot words made of the object names (the scene's, given with ``--objects``, else the catalogue's) and
   the relation phrases.
2. **Correct the recognised text against the lexicon** (`correct_text`): a relation word followed by
   "on" or "and" where only "of" makes a relation phrase ("left on the mug" -> "left of the mug",
   "in back on" -> "in back of", "left and the" -> "left of the"), and words that are not English words
   of the narration lexicon but are close in spelling to an object name (``difflib``; "tenderine" ->
   "tangerine").
3. **Drop uncertain goals** (`judge`): an utterance is kept only if it parses, both its phrases name a
   known object, and the recogniser's word probabilities in it are not too low; the others are
   dropped (their frames are not trained on) and counted.

The lexicon of English words comes from `narrated.language.lexicon` (read only) and the catalogue
(`narrated.sim.assets`); nothing is downloaded.
"""

from __future__ import annotations

import difflib
import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass

#: Minimum recogniser probability of every word of a kept utterance (chosen on validation narrations;
#: see docs/language.md).
DEFAULT_MIN_PROBABILITY = 0.1

#: How close (difflib ratio) an unknown word must be to an object name to be replaced by it.
SPELLING_CUTOFF = 0.75

_SIDE_ON = re.compile(r"\b(left|right|back|front|rear|side|inside)\s+(on|and)\s+(?=(the|a|an|this|that|my|your)\b)",
                      re.IGNORECASE)
#: "alright on the box" / "all right on the box": tiny.en's hearing of "right of the box".
_ALRIGHT_ON = re.compile(r"\b(?:all right|alright)\s+on\s+(?=(the|a|an|this|that|my|your)\b)", re.IGNORECASE)

#: Words that carry a goal's relation; their recognition probability counts (with the object names').
RELATION_WORDS = frozenset({"in", "on", "of", "inside", "into", "onto", "top", "behind", "back", "front", "left",
                            "right", "side", "rear", "within", "upon", "atop", "ahead"})


@dataclass(frozen=True)
class Judgement:
    """What `judge` decided about one recognised utterance.

    Attributes:
        text: the corrected utterance.
        goal: the parsed goal, or None when dropped.
        reason: why it was dropped (None when kept).
        corrections: the replacements made ("left on -> left of", "tenderine -> tangerine").
    """

    text: str
    goal: object | None
    reason: str | None
    corrections: tuple[str, ...] = ()


def object_names(objects: Sequence[str] | None = None) -> list[str]:
    """Object names to expect: `objects` with their catalogue synonyms, else every catalogue name."""
    from narrated.sim.assets import catalogue, lookup

    if not objects:
        return sorted({name for spec in catalogue() for name in spec.names})
    names = []
    for phrase in objects:
        spec = lookup(phrase)
        names += [phrase.strip().lower(), *(spec.names if spec else ())]
    return list(dict.fromkeys(names))


def decoder_hints(objects: Sequence[str] | None = None) -> tuple[str, str]:
    """(initial prompt, hot words) for faster-whisper naming the objects and the relation phrases."""
    from narrated.demos.asr import DEFAULT_PROMPT

    names = object_names(objects)
    prompt = f"{DEFAULT_PROMPT} Objects: {', '.join(names)}."
    hotwords = " ".join([*names, "left of", "right of", "in back of", "in front of", "inside", "on top of"])
    return prompt, hotwords


@functools.lru_cache(maxsize=1)
def _english_words() -> frozenset[str]:
    """Words the narration lexicon knows: closed classes and verbs (`narrated.language.lexicon`), relation
    phrases, colours, fillers."""
    from narrated.language import lexicon
    from narrated.language.relations import SUPPORTED_PHRASES, UNSUPPORTED_PHRASES
    from narrated.sim.assets import COLORS

    words: set[str] = set(COLORS)
    for value in vars(lexicon).values():
        if isinstance(value, (set, frozenset)) and all(isinstance(v, str) for v in value):
            words |= {w for v in value for w in v.split()}
    for phrase in (*SUPPORTED_PHRASES, *UNSUPPORTED_PHRASES):
        words |= set(phrase.split())
    words |= {"okay", "ok", "alright", "right", "um", "uh", "so", "now", "here", "and", "then", "down", "little",
              "round", "flat", "square", "small", "big", "toy", "coffee", "i", "i'm", "let's", "let", "me"}
    return frozenset(words)


def correct_text(text: str, objects: Sequence[str] | None = None) -> tuple[str, tuple[str, ...]]:
    """The utterance with relation words and object names repaired against the lexicon, and the repairs."""
    corrections: list[str] = []

    def of(match: re.Match) -> str:
        corrections.append(f"{match.group(1)} {match.group(2)} -> {match.group(1)} of")
        return f"{match.group(1)} of "

    def alright(match: re.Match) -> str:
        corrections.append(f"{match.group(0).strip()} -> right of")
        return "right of "

    text = _ALRIGHT_ON.sub(alright, _SIDE_ON.sub(of, text))
    names = object_names(objects)
    name_words = sorted({w for name in names for w in name.split()})
    known = _english_words() | set(name_words)
    out = []
    for token in re.findall(r"\S+", text):
        core = re.sub(r"^\W+|\W+$", "", token).lower()
        if core and core.isalpha() and core not in known:
            close = difflib.get_close_matches(core, name_words, n=1, cutoff=SPELLING_CUTOFF)
            if close:
                corrections.append(f"{core} -> {close[0]}")
                token = token.lower().replace(core, close[0])
        out.append(token)
    return " ".join(out), tuple(corrections)


def judge(text: str, probabilities: Sequence[float] = (), objects: Sequence[str] | None = None,
          min_probability: float = DEFAULT_MIN_PROBABILITY, correct: bool = True) -> Judgement:
    """Correct one recognised utterance and decide whether its goal is certain enough to train on.

    Args:
        text: the recognised utterance.
        probabilities: the recogniser's probability of each of its words (empty: not checked).
        objects: the scene's object names (None: the catalogue's).
        min_probability: drop the utterance when any word is less probable than this.
        correct: repair the text first (`correct_text`).
    """
    from narrated.language import ParseError, parse_goal
    from narrated.sim.assets import lookup

    corrections: tuple[str, ...] = ()
    heard = text
    if correct:
        text, corrections = correct_text(text, objects)
    try:
        goal = parse_goal(text)
    except ParseError as error:
        return Judgement(text, None, f"unparseable ({error.reason})", corrections)
    names = set(object_names(objects))
    for phrase in (goal.subject, goal.object):
        words = phrase.split()
        if lookup(phrase) is None and not any(" ".join(words[i:]) in names for i in range(len(words))):
            return Judgement(text, None, f"{phrase!r} names no known object", corrections)
    subject, obj = lookup(goal.subject), lookup(goal.object)
    if subject is not None and obj is not None and subject.name == obj.name:
        return Judgement(text, None, f"subject and object both name a {subject.name}", corrections)
    lowest = goal_word_probability(heard, probabilities, objects)
    if lowest is not None and lowest < min_probability:
        return Judgement(text, None, f"a goal word was heard with probability {lowest:.2f} < {min_probability:g}",
                         corrections)
    return Judgement(text, goal, None, corrections)


def goal_word_probability(text: str, probabilities: Sequence[float], objects: Sequence[str] | None = None):
    """The lowest recognition probability of the words that carry a goal (object names, relation words, and
    words the correction would replace), or None when probabilities are not given word for word."""
    tokens = re.findall(r"\S+", text)
    if not probabilities or len(probabilities) != len(tokens):
        return min(probabilities) if probabilities else None
    name_words = {w for name in object_names(objects) for w in name.split()}
    known = _english_words() | name_words
    cores = [re.sub(r"^\W+|\W+$", "", t).lower() for t in tokens]
    chosen = [p for core, p in zip(cores, probabilities, strict=True)
              if core in name_words or core in RELATION_WORDS or (core.isalpha() and core not in known)]
    return min(chosen) if chosen else None
