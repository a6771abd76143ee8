"""Parse a narration utterance into a spatial `Goal`: subject, relation, object, and their token spans.

Two backends sit behind `parse`:

* ``"rule"`` (the default) needs no model. It removes disfluencies, finds relation phrases with the
  synonym tables of `narrated.language.relations`, and reads noun phrases as runs of content words
  (everything not in the closed classes of `narrated.language.lexicon`). Besides subject–relation–object
  order ("I am placing the can on the book", "the orange should be in the bowl") it knows containment
  turned around ("the bowl now holds the orange"), possession ("the book has the can on it"), a
  fronted relation ("into the bowl goes the orange"), several clauses with a pronoun for the subject
  ("take the book and put it in the oven"), and relations that only say where the object is now
  ("slide the block that is on the table into the drawer").
* ``"spacy"`` reads the same relation phrases, then takes subject and object from a spaCy dependency
  parse (`narrated.language.spacy_backend`); it needs the optional ``spacy`` extra.
* ``"auto"`` is the rule backend, falling back to spaCy (when installed) on sentences it cannot parse.
"""

from __future__ import annotations

from dataclasses import dataclass

from narrated.config.choices import PARSER_BACKENDS, ParserBackend
from narrated.errors import NarratedError
from narrated.goals import RELATIONS, Goal
from narrated.language import lexicon
from narrated.language.relations import (
    CONTAINMENT_VERBS,
    POSSESSION_VERBS,
    RelationMatch,
    find_relations,
    match_relation,
)
from narrated.language.tokenize import clause_breaks, tokenize

BACKENDS = PARSER_BACKENDS

Span = tuple[int, int]


class ParseError(NarratedError, ValueError):
    """An utterance could not be read as a spatial goal.

    Attributes:
        sentence: the utterance.
        reason: why, in a few words.
    """

    def __init__(self, sentence: str, reason: str) -> None:
        self.sentence = sentence
        self.reason = reason
        super().__init__(f"cannot parse {sentence!r}: {reason}")


class UnsupportedRelationError(ParseError):
    """The utterance names a relation the system recognises but does not support (e.g. "under").

    Attributes:
        relation: the relation's name, e.g. ``"next to"``.
    """

    def __init__(self, sentence: str, relation: str) -> None:
        self.relation = relation
        super().__init__(
            sentence,
            f"the relation {relation!r} is not supported; supported relations are {', '.join(RELATIONS)}",
        )


@dataclass(frozen=True)
class ParsedGoal:
    """A parsed utterance.

    Spans are half-open ``(start, end)`` indices into `tokens`; ``" ".join(tokens[start:end])`` is the
    subject or object phrase (determiners are outside the span) and the words that name the relation.

    Attributes:
        goal: the spatial goal.
        tokens: ``tokenize(sentence)``.
        subject_span: tokens of the subject phrase.
        relation_span: tokens that name the relation (the verb, for "the bowl holds the orange").
        object_span: tokens of the object phrase.
        backend: the backend that parsed it, ``"rule"`` or ``"spacy"``.
    """

    goal: Goal
    tokens: tuple[str, ...]
    subject_span: Span
    relation_span: Span
    object_span: Span
    backend: str = "rule"

    def phrase(self, span: Span) -> str:
        """The words of a span, joined by spaces."""
        return " ".join(self.tokens[span[0] : span[1]])


def parse(sentence: str, backend: ParserBackend = "rule") -> ParsedGoal:
    """Parse a narration utterance into a goal and the token spans of its parts.

    Args:
        sentence: e.g. ``"I am placing the coca cola can on top of the book"``.
        backend: ``"rule"`` (default, no model), ``"spacy"`` (dependency parse; needs the ``spacy``
            extra), or ``"auto"`` (rule, then spaCy if installed when the rules fail).

    Returns:
        The parse; e.g. ``.goal == Goal("coca cola can", "on", "book")``.

    Raises:
        UnsupportedRelationError: the relation is recognised but unsupported ("under", "next to", ...).
        ParseError: no subject, relation or object could be found; the message says which.
        ValueError: unknown backend.
    """
    if backend == "rule":
        return _parse_rule(sentence)
    if backend == "spacy":
        from narrated.language.spacy_backend import parse_spacy

        return parse_spacy(sentence)
    if backend == "auto":
        try:
            return _parse_rule(sentence)
        except UnsupportedRelationError:
            raise
        except ParseError:
            from narrated.language.spacy_backend import parse_spacy, spacy_available

            if not spacy_available():
                raise
            return parse_spacy(sentence)
    raise ValueError(f"unknown parser backend {backend!r}; choose one of {', '.join(BACKENDS)}")


def parse_goal(sentence: str, backend: ParserBackend = "rule") -> Goal:
    """The goal of an utterance: ``parse(sentence, backend).goal``."""
    return parse(sentence, backend).goal


# ------------------------------------------------------------------------------------------ rule backend


class _Words:
    """The tokens of a sentence with disfluencies removed, remembering each word's token index and
    whether punctuation comes before it (`breaks`)."""

    def __init__(self, sentence: str) -> None:
        self.sentence = sentence
        self.tokens = tokenize(sentence)
        punctuated = clause_breaks(sentence)
        kept = [(i, t) for i, t in enumerate(self.tokens) if t not in lexicon.DISFLUENCIES]
        self.index = [i for i, _ in kept]
        self.words = [t for _, t in kept]
        self.breaks = [k > 0 and any(punctuated[self.index[k - 1] + 1 : i + 1]) for k, (i, _) in enumerate(kept)]

    def clause_start(self, end: int) -> int:
        """Index of the first word of the clause that word `end` belongs to.

        A clause starts after punctuation, or after "and" / "then" / "so" ... when a verb or pronoun
        follows ("take the book and put it in the oven").
        """
        words = self.words
        for k in range(min(end, len(words) - 1), 0, -1):
            if self.breaks[k]:
                return k
            if words[k - 1] in lexicon.CLAUSE_LINKS and (words[k] in lexicon.VERBS or words[k] in lexicon.PRONOUNS):
                return k
        return 0

    def span(self, start: int, end: int) -> Span:
        """Token span of words ``[start, end)``."""
        return (self.index[start], self.index[end - 1] + 1)

    def phrase(self, start: int, end: int) -> str:
        return " ".join(self.words[start:end])


def _is_content(words: list[str], i: int, np_started: bool) -> bool:
    """Whether ``words[i]`` can be part of a noun phrase here (`np_started`: a noun phrase runs into it)."""
    word = words[i]
    following = words[i + 1] if i + 1 < len(words) else ""
    previous = words[i - 1] if i > 0 else ""
    if word in lexicon.MODALS:
        # "can" is a noun inside a phrase ("the coca cola can"), a modal before a verb or pronoun.
        if word != "can" or following in lexicon.BASE_VERBS or following in lexicon.PRONOUNS:
            return False
        return np_started or previous in lexicon.DETERMINERS
    if match_relation(words, i) is not None:
        return False
    if word not in lexicon.CLOSED:
        return True
    opened = np_started or previous in lexicon.NOUN_DETERMINERS
    if word in lexicon.POSITION_WORDS or (word in lexicon.VERBS and word.endswith(("ing", "ed"))):
        # "the left plate", "the back burner", "the sliding cabinet", "the grasped block"
        return opened and i + 1 < len(words) and _is_content(words, i + 1, np_started=True)
    if word in lexicon.NOUN_VERBS:
        # "the sink", "the toilet paper roll"; but a plural before it is its subject ("the cups stand ...").
        plural_before = np_started and previous.endswith("s") and not previous.endswith("ss")
        return opened and not plural_before
    # "the sink", "a slice", "the clean plate", "2 slices": a verb form no verb would follow.
    verb_form = word in lexicon.VERBS and word not in lexicon.AUXILIARIES
    return verb_form and (previous in lexicon.NOUN_DETERMINERS or previous in lexicon.NUMBERS or previous.isdigit())


def _noun_phrase_at(words: list[str], i: int, stop: int, breaks: list[bool] | None = None) -> int:
    """End of the noun phrase starting at content word `i` (exclusive), not past `stop`.

    With `breaks` (punctuation before each word) a phrase ends at punctuation ("the knife, rinse it").
    """
    j = i
    while j < stop:
        if j > i and breaks is not None and breaks[j] and words[j - 1] not in lexicon.COLOURS:
            break
        if _is_content(words, j, np_started=j > i):
            j += 1
        elif words[j] == "of" and j > i and j + 1 < stop and _is_content(words, j + 1, np_started=True):
            j += 2  # "a can of soup"
        elif (
            words[j] in {"and", "or"}
            and j > i
            and words[j - 1] in lexicon.COLOURS
            and j + 1 < stop
            and words[j + 1] in lexicon.COLOURS
        ):
            j += 2  # "the yellow and white mug"
        else:
            break
    return j


def _first_noun_phrase(
    words: list[str], start: int, stop: int, strict: bool, breaks: list[bool] | None = None
) -> tuple[int, int] | str:
    """The first noun phrase naming a scene object in ``words[start:stop]``, or why there is none.

    With `strict` only determiners and adverbs may come before it (the object right after a relation).
    With `breaks` a phrase ends at punctuation.
    """
    i = start
    while i < stop:
        word = words[i]
        if _is_content(words, i, np_started=False):
            end = _noun_phrase_at(words, i, stop, breaks)
            following = words[end] if end < len(words) else ""
            # A content word that no determiner opens and a determiner or pronoun follows is most likely
            # a verb missing from the lexicon ("I'm chucking the ball ...").
            unknown_verb = (i == 0 or words[i - 1] not in lexicon.DETERMINERS) and (
                (end - i == 1 and word.endswith("ing"))
                or following in lexicon.DETERMINERS
                or following in lexicon.PRONOUNS
            )
            if words[end - 1] in lexicon.ABSTRACT_NOUNS or (unknown_verb and not strict):
                i = end
                continue
            if word == "one" and end - i > 1:  # "one orange"
                i += 1
            return i, end
        if strict and (word in lexicon.PRONOUNS or word in lexicon.VERBS):
            return f"the words after it ({' '.join(words[start:stop])!r}) name no object"
        if strict and match_relation(words, i) is not None:
            break
        i += 1
    return "no noun phrase"


def _parse_rule(sentence: str) -> ParsedGoal:
    text = _Words(sentence)
    words = text.words
    if not words:
        raise ParseError(sentence, "it has no words")
    matches = find_relations(words)
    attempts = [_containment(text, matches)]
    for number, match in enumerate(matches):
        following = matches[number + 1].start if number + 1 < len(matches) else len(words)
        attempts.append(_subject_relation_object(text, match, following))
    reasons = [attempt for attempt in attempts if isinstance(attempt, str)]
    found = [attempt for attempt in attempts if not isinstance(attempt, str)]
    # A relation that only says where the object is now or comes from ("the block that is on the table",
    # "take the can out of the pot") gives way to a later one ("... and put it on the table").
    goals = [attempt for attempt in found if not _is_background(text, *attempt)] or found
    if goals:
        subject, match, obj = goals[0]
        if not match.supported:
            raise UnsupportedRelationError(sentence, match.name)
        return ParsedGoal(
            goal=Goal(text.phrase(*subject), match.relation, text.phrase(*obj)),
            tokens=tuple(text.tokens),
            subject_span=text.span(*subject),
            relation_span=text.span(match.start, match.end),
            object_span=text.span(*obj),
            backend="rule",
        )
    if not matches:
        raise ParseError(sentence, f"it names no spatial relation (say one of: {', '.join(RELATIONS)}, or a synonym)")
    raise ParseError(sentence, "; ".join(reason for reason in reasons if reason))


def _subject_relation_object(text: _Words, match: RelationMatch, following: int):
    """Subject before the relation and object after it; or, for a fronted relation, the reverse."""
    words = text.words
    name = " ".join(words[match.start : match.end])
    obj = _first_noun_phrase(words, match.end, following, strict=True)
    if isinstance(obj, str):
        return f"{name!r}: {obj}"
    subject = _subject_before(text, match.start)
    if isinstance(subject, str):
        # "into the bowl goes the orange": the subject comes after the object.
        fronted = all(word in lexicon.ADVERBS for word in words[: match.start])
        subject = _first_noun_phrase(words, obj[1], len(words), strict=False) if fronted else subject
        if isinstance(subject, str):
            return f"{name!r}: nothing before it names the object that moves"
    return subject, match, obj


def _subject_before(text: _Words, relation_start: int) -> tuple[int, int] | str:
    """The object that moves, named before the relation.

    The first noun phrase of the relation's own clause ("walk to the sink and put the sponge in the
    sink" → sponge); if that clause names it with a pronoun, the object the pronoun stands for ("take the
    book and put it in the oven" → book); else the first noun phrase of the sentence.
    """
    words = text.words
    start = text.clause_start(relation_start)
    if start > 0:
        subject = _first_noun_phrase(words, start, relation_start, strict=False, breaks=text.breaks)
        if not isinstance(subject, str):
            return subject
        if any(word in lexicon.OBJECT_PRONOUNS for word in words[start:relation_start]):
            antecedent = _antecedent(text, start)
            if antecedent is not None:
                return antecedent
    return _first_noun_phrase(words, 0, relation_start, strict=False, breaks=text.breaks)


def _noun_phrases(text: _Words, start: int, stop: int) -> list[tuple[int, int]]:
    """Every noun phrase naming a scene object in ``words[start:stop]``, left to right."""
    phrases = []
    while start < stop:
        phrase = _first_noun_phrase(text.words, start, stop, strict=False, breaks=text.breaks)
        if isinstance(phrase, str):
            break
        phrases.append(phrase)
        start = phrase[1]
    return phrases


def _antecedent(text: _Words, stop: int) -> tuple[int, int] | None:
    """What a pronoun after ``words[:stop]`` stands for: the last object handled there, i.e. the last
    noun phrase not introduced by a preposition ("pick up the mug from the table and put it ..." → mug)."""
    words = text.words
    relation_ends = {match.end for match in find_relations(words[:stop])}
    handled = []
    for start, end in _noun_phrases(text, 0, stop):
        before = start - 1
        while before >= 0 and (words[before] in lexicon.DETERMINERS or words[before] in lexicon.NUMBERS):
            before -= 1
        if before < 0 or (words[before] not in lexicon.PLACE_PREPOSITIONS and before + 1 not in relation_ends):
            handled.append((start, end))
    return handled[-1] if handled else None


def _is_background(text: _Words, subject: tuple[int, int], match: RelationMatch, obj: tuple[int, int]) -> bool:
    """Whether a relation says where the subject is or comes from rather than where it should go: it is
    "out of" / "away from", or a description follows the noun phrase right before it ("the block that is
    on the table", "the red block lying on the table")."""
    if match.name in {"outside", "away from"}:
        return True
    words = text.words
    start = text.clause_start(match.start)
    if words[start : start + 2] in (["there", "is"], ["there", "'s"], ["there", "are"]):
        return True  # "there is a knife on the counter, put it in the drawer"
    before = [phrase for phrase in _noun_phrases(text, start, match.start) if phrase[1] <= match.start]
    if not before:
        return False
    between = words[before[-1][1] : match.start]
    return bool(between) and between[0] in lexicon.DESCRIPTION_WORDS and len(between) <= 3


def _containment(text: _Words, matches: list[RelationMatch]):
    """ "the bowl (now) holds the orange" → orange in bowl; "the book has the can on it" → can on book."""
    words = text.words
    for i, word in enumerate(words):
        if word not in CONTAINMENT_VERBS and word not in POSSESSION_VERBS:
            continue
        container = _first_noun_phrase(words, 0, i, strict=False)
        if isinstance(container, str):
            continue
        contents = _first_noun_phrase(words, i + 1, len(words), strict=True)
        if isinstance(contents, str):
            continue
        trailing = [m for m in matches if m.start == contents[1]]
        rest = words[trailing[0].end :] if trailing else words[contents[1] :]
        if any(w not in lexicon.ADVERBS and w not in lexicon.PRONOUNS for w in rest):
            continue
        if trailing:
            relation = trailing[0]
        elif word in CONTAINMENT_VERBS:
            relation = RelationMatch(i, i + 1, "in", "in")
        else:
            continue
        return contents, relation, container
    return ""
