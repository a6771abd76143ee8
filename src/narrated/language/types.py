"""The parser's shared types: what `narrated.language.parse` returns and the errors it raises.

Both backends (`narrated.language.parser`'s rules and `narrated.language.spacy_backend`) build these, so
they live below both.
"""

from __future__ import annotations

from dataclasses import dataclass

from narrated.errors import NarratedError
from narrated.goals import RELATIONS, Goal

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


class NegatedRelationError(ParseError):
    """The utterance says where an object is *not* ("the cup is not in the box", "no longer behind").

    Attributes:
        relation: the negated relation, e.g. ``"in"``.
    """

    def __init__(self, sentence: str, relation: str) -> None:
        self.relation = relation
        super().__init__(sentence, f"the relation {relation!r} is negated; a goal says where an object should be")


class NoGoalError(ParseError):
    """The utterance's relations say where something is or where the narrator goes, not where an object
    should go ("pick up the block lying in the drawer", "walk to the counter left of the stove")."""


class MultipleGoalsError(ParseError):
    """The utterance states several goals at once; `parse_all` returns them, one per demonstration.

    Attributes:
        goals: the parses, in the utterance's order.
    """

    def __init__(self, sentence: str, goals: tuple[ParsedGoal, ...], reason: str | None = None) -> None:
        self.goals = goals
        listed = "; ".join(f"{g.goal.subject} {g.goal.relation} {g.goal.object}" for g in goals)
        super().__init__(
            sentence,
            reason
            or f"it states {len(goals)} goals at once ({listed}); narrate one placement per utterance, "
            "or split it with parse_all",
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
        confidence: how sure the parser is, from 0 to 1 (see `UNSURE`): 1 for the constructions it
            reads reliably, less where it guessed (a word it does not know inside a phrase, a pronoun's
            antecedent, a subject found outside the relation's clause, backends that disagree).
    """

    goal: Goal
    tokens: tuple[str, ...]
    subject_span: Span
    relation_span: Span
    object_span: Span
    backend: str = "rule"
    confidence: float = 1.0

    def phrase(self, span: Span) -> str:
        """The words of a span, joined by spaces."""
        return " ".join(self.tokens[span[0] : span[1]])


#: Below this confidence a parse is a guess: a pipeline that must not mislabel drops it (and says so).
UNSURE = 0.6


class UnsureParseError(ParseError):
    """The parser read a goal but is not sure of it (its confidence is below `UNSURE`): a guess that a
    pipeline must not use as a label.

    Attributes:
        parsed: the guess.
    """

    def __init__(self, sentence: str, parsed: ParsedGoal) -> None:
        self.parsed = parsed
        goal = parsed.goal
        super().__init__(
            sentence, f"unsure parse ({goal.subject} {goal.relation} {goal.object}, confidence {parsed.confidence:.2f})"
        )
