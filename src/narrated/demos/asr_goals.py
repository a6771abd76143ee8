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
from dataclasses import dataclass, replace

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
        recovered: the goal comes from a second reading of the utterance's audio (`recover`).
        confidence: the parser's confidence in the goal (`narrated.language.ParsedGoal.confidence`).
    """

    text: str
    goal: object | None
    reason: str | None
    corrections: tuple[str, ...] = ()
    recovered: bool = False
    confidence: float = 1.0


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
    from narrated.language import UNSURE, ParseError, parse
    from narrated.sim.assets import lookup

    corrections: tuple[str, ...] = ()
    heard = text
    if correct:
        text, corrections = correct_text(text, objects)
    try:
        parsed = parse(text)
    except ParseError as error:
        return Judgement(text, None, f"unparseable ({error.reason})", corrections)
    goal = parsed.goal
    if parsed.confidence < UNSURE:  # the parser's own doubt counts as the recogniser's does
        return Judgement(text, None, f"unsure parse (confidence {parsed.confidence:.2f})", corrections)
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
    return Judgement(text, goal, None, corrections, confidence=parsed.confidence)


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


#: A kept utterance with a goal word heard less probably than this is read again (`verify`; chosen on seed 2:
#: 20 of 50 kept utterances, 6 of them wrong, 4 of those put right and none made wrong).
VERIFY_BELOW = 0.5

_COLOURS = ("white", "black", "red", "green", "blue", "yellow", "orange", "purple")

#: Least average log probability per token of the second reading that recovers a goal, and the margin by
#: which it must beat a reading with another goal (chosen on seeds 1-2 of benchmarks/asr_accuracy.py, not
#: on the reported seed 0; see docs/language.md).
MIN_RECOVERY_LOGPROB = -0.45
RECOVERY_MARGIN = 0.2


def _second_readings(media, start: float, end: float, objects, model, alternatives: int = 5):
    """The n best readings of an utterance's audio, primed with the scene's vocabulary, and of those the
    (judgement, log probability) of each that names a certain, plainly parsed goal."""
    from narrated.demos.asr import BUNDLED, transcribe_alternatives

    prompt, _ = decoder_hints(objects)
    prompt = f"{prompt} Colours: {', '.join(_COLOURS)}."
    readings = transcribe_alternatives(media, max(0.0, start - 0.2), end + 0.3, model=model or BUNDLED,
                                       initial_prompt=prompt, alternatives=alternatives)
    judged = [(judge(text, (), objects), logprob) for text, logprob in readings]
    # A second reading is itself a guess: only a plainly read goal counts (parser confidence 1).
    return readings, [(v, lp) for v, lp in judged if v.goal is not None and v.confidence >= 1.0]


def verify(media, start: float, end: float, first: Judgement, objects: Sequence[str] | None = None,
           model: str | None = None) -> Judgement:
    """A second look at a kept utterance one of whose goal words was heard improbably (below `VERIFY_BELOW`):
    "ball" heard as "bowl" passes every lexicon check. The best reading of `recover`'s second pass replaces
    the first when it names another goal, is sure enough (`MIN_RECOVERY_LOGPROB`) and beats the best reading
    of the first's goal by `RECOVERY_MARGIN` / 2; otherwise the first stands."""
    _, certain = _second_readings(media, start, end, objects, model)
    if not certain:
        return first
    best, best_logprob = certain[0]
    goal = _catalogue_goal(first.goal)
    if _catalogue_goal(best.goal) == goal or best_logprob < MIN_RECOVERY_LOGPROB:
        return first
    first_logprob = next((lp for v, lp in certain if _catalogue_goal(v.goal) == goal), None)
    if first_logprob is not None and best_logprob - first_logprob < RECOVERY_MARGIN / 2:
        return first
    return replace(best, recovered=True)


def _catalogue_goal(goal) -> tuple:
    from narrated.sim.assets import lookup

    subject, obj = lookup(goal.subject), lookup(goal.object)
    return (subject.name if subject else goal.subject, goal.relation, obj.name if obj else goal.object)


def recover(media, start: float, end: float, heard: str, objects: Sequence[str] | None = None,
            model: str | None = None, alternatives: int = 5) -> Judgement:
    """A second look at an utterance whose goal was uncertain: its audio alone, decoded again with the scene's
    object names and the relation phrases in the prompt (`decoder_hints`), keeping the beam's `alternatives`
    best readings (`narrated.demos.asr.transcribe_alternatives`).

    The best reading that names a certain goal (`judge`) is kept when the recogniser is sure enough of it
    (average log probability per token at least `MIN_RECOVERY_LOGPROB`), its parse is plain (confidence 1),
    and no reading with another goal comes within `RECOVERY_MARGIN` of it (the first reading's own goal, which
    was doubted, is no rival); otherwise the utterance stays dropped.

    Args:
        media: the audio or video file.
        start, end: the utterance's first and last word times, in seconds.
        heard: the first reading (returned, with the reason, when nothing is recovered).
        objects: the scene's object names (None: the catalogue's).
        model: the recogniser (`narrated.demos.asr.resolve_model`; None: the bundled one).
    """
    readings, certain = _second_readings(media, start, end, objects, model, alternatives)
    if not certain:
        return Judgement(heard, None, f"no reading of {len(readings)} on a second pass names a certain goal")
    best, best_logprob = certain[0]
    goal = _catalogue_goal(best.goal)
    # The first reading's goal was doubted (a goal word heard improbably): a second reading of it is no rival.
    first = judge(heard, (), objects)
    doubted = _catalogue_goal(first.goal) if first.goal is not None else None
    rival = next((lp for verdict, lp in certain[1:] if _catalogue_goal(verdict.goal) not in (goal, doubted)), None)
    if best_logprob < MIN_RECOVERY_LOGPROB:
        return Judgement(heard, None, f"second pass unsure (log probability {best_logprob:.2f} < "
                                      f"{MIN_RECOVERY_LOGPROB:g}: {best.text!r})")
    if rival is not None and best_logprob - rival < RECOVERY_MARGIN:
        return Judgement(heard, None, f"second pass ambiguous ({best.text!r} or another goal)")
    return Judgement(best.text, best.goal, None, best.corrections, recovered=True)


def split_narrations(heard: Sequence[tuple]) -> list[tuple]:
    """Utterances with two narrations run together (no pause between them: "... on top of the purple book,
    and I am putting the lego block left of the bowl") cut in two where the second goal's clause begins.

    Args:
        heard: (cue, its recognised words) per utterance (`narrated.demos.asr.transcribe_heard`).

    Returns:
        The same, with each such utterance replaced by its two parts, each timed to its own words.
    """
    from narrated.demos.format import Cue

    out = []
    for cue, words in heard:
        cut = _second_narration(words)
        if cut is None:
            out.append((cue, words))
            continue
        for part in (words[:cut], words[cut:]):
            out.append((Cue(part[0].start, max(w.end for w in part), " ".join(w.text.strip() for w in part)), part))
    return out


_LINKS = frozenset({"and", "then", "so", "now", "okay", "alright"})


def _second_narration(words: Sequence) -> int | None:
    """Index of the word that starts a second narration in `words`, or None when they state one goal."""
    from narrated.language import ParseError, parse_all
    from narrated.language.tokenize import clause_breaks, tokenize_with_offsets

    text = " ".join(w.text.strip() for w in words)
    try:
        goals = parse_all(text)
    except ParseError:
        return None
    if len(goals) < 2 or goals[0].goal.subject == goals[1].goal.subject:
        return None
    tokens, breaks = tokenize_with_offsets(text), clause_breaks(text)
    first_end, second_start = goals[0].object_span[1], goals[1].subject_span[0]
    # The clause of the second goal begins after punctuation, or at a linking word before its subject.
    start = next((k for k in range(first_end, second_start + 1) if breaks[k]), None)
    if start is None:
        start = next((k for k in range(first_end, second_start) if tokens[k][0] in _LINKS), None)
    if start is None or start == 0:
        return None
    starts, offset = [], 0
    for word in words:  # the words are joined by single spaces in `text`
        starts.append(offset)
        offset += len(word.text.strip()) + 1
    cut = next((index for index, begins in enumerate(starts) if begins >= tokens[start][1]), None)
    return cut if cut else None


def judge_or_recover(media, heard, text: str, probabilities: Sequence[float] = (),
                     objects: Sequence[str] | None = None, min_probability: float = DEFAULT_MIN_PROBABILITY,
                     model: str | None = None) -> Judgement:
    """`judge` an utterance; if its goal is uncertain, `recover` it from its audio before giving up.

    Args:
        media: the audio or video file.
        heard: the utterance as recognised, timed to its words (a `Cue`).
        text: its text (the cue's, or a stretched copy's).
        probabilities, objects, min_probability: as `judge`.
        model: as `recover`.

    Returns:
        The first judgement if it is certain (checked by `verify` when a goal word was heard improbably),
        else the second pass's; a drop gives both reasons.
    """
    verdict = judge(text, probabilities, objects, min_probability)
    if verdict.goal is not None:
        lowest = goal_word_probability(text, probabilities, objects)
        if lowest is not None and lowest < VERIFY_BELOW:
            return verify(media, heard.start, heard.end, verdict, objects, model)
        return verdict
    second = recover(media, heard.start, heard.end, text, objects, model)
    if second.goal is not None:
        return second
    return replace(verdict, reason=f"{verdict.reason}; read again: {second.reason}")

