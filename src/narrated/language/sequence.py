"""Goal sequences from one instruction: "put the duck in the red box, then put it left of the bowl".

`parse_sequence` cuts an instruction into clauses at the words that order steps ("then", "and then",
"after that", "afterwards", "next", "finally", "first ... second ...", "before that", "before you ...",
"after you ...", and at sentence and semicolon breaks), reads each clause with the single-goal parser
(`narrated.language.parser.parse_all`, which also reads coordinated goals inside a clause: "put the mug in
the tray and the lego in the box"), and puts the goals in the order they are to be done: "X after you Y"
and "X, but before that Y" are Y then X. A clause whose subject is a pronoun ("then put it left of the
bowl") moves the object the clause before it moved.

What it refuses, before anything can move (each a `ParseError` with one line that says why):

* `UnsupportedInstructionError` (``kind="negated"``): a clause that says what not to do ("don't put the
  orange in the bowl", "never ..."), and ``kind="question"``: a question ("is the duck in the box?",
  "where is the red box?"). A polite request ("could you put the cube in the tray?") is an instruction.
* `ClauseError`: a clause that states no goal ("... and then dance around", "... then put the ball
  into"), named in the message.

One goal stays the common case: a sentence without ordering words gives what `parse_all` gives.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from narrated.config.choices import ParserBackend
from narrated.goals import Goal
from narrated.language.lexicon import OBJECT_PRONOUNS, VERBS
from narrated.language.parser import parse_all
from narrated.language.tokenize import clause_breaks, tokenize_with_offsets
from narrated.language.types import NegatedRelationError, ParsedGoal, ParseError


class ClauseError(ParseError):
    """A clause of an instruction states no goal the robot can carry out.

    Attributes:
        clause: the clause's words.
    """

    def __init__(self, sentence: str, clause: str, reason: str) -> None:
        self.clause = clause
        super().__init__(sentence, f"the clause {clause!r} states no goal ({reason})")


class UnsupportedInstructionError(ParseError):
    """An instruction the robot must not carry out as a goal: negated ("don't ...") or a question.

    Attributes:
        kind: ``"negated"`` or ``"question"``.
        clause: the clause that makes it so.
    """

    def __init__(self, sentence: str, kind: str, clause: str) -> None:
        self.kind, self.clause = kind, clause
        reason = (f"{clause!r} says what not to do; say what should be done (the robot carries out goals, "
                  "never their negation)" if kind == "negated" else
                  "it is a question; say what to do, e.g. 'put the duck in the red box'")
        super().__init__(sentence, reason)


@dataclass(frozen=True)
class SequencedGoal:
    """One step of an instruction.

    Attributes:
        goal: the spatial goal.
        clause: the instruction's words this goal was read from (a pronoun as the user said it).
        parse: the single-goal parser's reading of the clause (its spans index ``parse.tokens``, the
            clause's tokens, with a resolved pronoun already replaced).
    """

    goal: Goal
    clause: str
    parse: ParsedGoal


#: Words that end a clause and start the next, after which the goals follow in the order said.
_THEN = {("then",), ("after", "that"), ("after", "this"), ("afterwards",), ("afterward",), ("next",),
         ("finally",), ("lastly",), ("second",), ("secondly",), ("third",), ("thirdly",),
         ("once", "that", "'s", "done"), ("once", "that", "is", "done"), ("when", "that", "'s", "done")}
#: Words that start a clause whose goal comes before the clause just said ("..., but before that ...").
_BEFORE_THAT = {("before", "that"), ("before", "this")}
#: "X before/after you Y": a clause of its own; after "after" it is done first.
_SUBORDINATE = ("before", "after")
_SUBJECT_PRONOUNS = frozenset({"you", "i", "we"})
_FIRST = frozenset({"first", "firstly"})
_QUESTION_WORDS = frozenset({"is", "are", "was", "were", "does", "did", "where", "what", "which", "who", "whose",
                             "why", "how", "whats"})
_REQUESTS = frozenset({"can", "could", "would", "will"})
_NEGATIONS = frozenset({"not", "n't", "never", "dont", "nothing", "nowhere"})


def parse_sequence(sentence: str, backend: ParserBackend = "rule") -> tuple[SequencedGoal, ...]:
    """The goals of an instruction, in the order they are to be carried out.

    Args:
        sentence: e.g. ``"put the duck in the red box, then put the orange to the left of the blue bowl
            and the can on the book"``.
        backend: the single-goal parser's backend for each clause (see `narrated.language.parser.parse`).

    Returns:
        One `SequencedGoal` per goal (one for a one-goal sentence).

    Raises:
        UnsupportedInstructionError: a negated clause or a question.
        ClauseError: a clause that states no goal, named.
        ParseError: the sentence as a whole names no goal (the parser's own errors, e.g. an unsupported
            relation).
    """
    if not isinstance(sentence, str) or not sentence.strip():
        raise ParseError(str(sentence), "the instruction is empty; say what to put where")
    sentence = _refuse_question(sentence)
    clauses = _clauses(sentence)
    steps: list[list[SequencedGoal]] = []
    moved: str | None = None
    for text, first in clauses:
        goals = _read_clause(sentence, text, moved, backend, several=len(clauses) > 1)
        moved = goals[-1].goal.subject
        steps.insert(len(steps) if not first else max(0, len(steps) - 1), goals)
    return tuple(goal for step in steps for goal in step)


def goal_sequence(sentence: str, backend: ParserBackend = "rule") -> list[Goal]:
    """The goals of `parse_sequence`, without the clauses."""
    return [step.goal for step in parse_sequence(sentence, backend)]


def _refuse_question(sentence: str) -> str:
    """The sentence, with a polite request's question mark dropped; `UnsupportedInstructionError` for a question."""
    words = [token for token, _, _ in tokenize_with_offsets(sentence)]
    if len(words) > 2 and words[0] in _REQUESTS and words[1] == "you":
        return sentence.rstrip().rstrip("?")  # "could you put the cube in the tray?" asks for an action
    if sentence.rstrip().endswith("?") or (words and words[0] in _QUESTION_WORDS):
        raise UnsupportedInstructionError(sentence, "question", sentence.strip())
    return sentence


def _clauses(sentence: str) -> list[tuple[str, bool]]:
    """The instruction's clauses in the order said: (text, comes before the clause said just before it)."""
    text = sentence.lower()
    tokens = tokenize_with_offsets(sentence)
    words = [token for token, _, _ in tokens]
    breaks = clause_breaks(sentence)
    cuts: list[tuple[int, int, bool]] = []  # (first word of the marker, first word of the clause, reversed)
    k = 0
    while k < len(words):
        marker = _marker_at(words, breaks, k)
        if marker is None and k > 0 and any(mark in text[tokens[k - 1][2] : tokens[k][1]] for mark in ".;!"):
            marker = (0, False)  # a new sentence, or a semicolon's clause
        if marker is not None:
            if marker[0] == 0:
                cuts.append((k, k, False))
                k += 1
                continue
            length, reverse = marker
            cuts.append((k, k + length, reverse))
            k += length
        else:
            k += 1
    # "after putting the duck in the box, put the orange in the bowl": the fronted clause ends at its comma
    if cuts and cuts[0][0] == 0 and words[0] == "after":
        comma = next((j for j in range(cuts[0][1] + 1, len(words)) if breaks[j]), None)
        if comma is not None:
            cuts = [(0, cuts[0][1], False), (comma, comma, False), *cuts[1:]]
    pieces, start, reverse = [], 0, False
    for marker_start, clause_start, reversed_ in [*cuts, (len(words), len(words), False)]:
        if marker_start > start:
            pieces.append((start, marker_start, reverse))
        start, reverse = clause_start, reversed_
    clauses = []
    for first, stop, reverse in pieces:
        while first < stop and words[first] in {"and", "but", ","}:
            first += 1  # the link before an ordering word ("and then", "but before that")
        while stop > first and words[stop - 1] in {"and", "but"}:
            stop -= 1
        if first < stop:
            clauses.append((text[tokens[first][1] : tokens[stop - 1][2]], reverse))
    return clauses or [(sentence, False)]


def _marker_at(words: list[str], breaks: list[bool], k: int) -> tuple[int, bool] | None:
    """(words the ordering marker at `k` takes, whether its clause comes first), or None if none starts there."""
    for phrases, reverse in ((_BEFORE_THAT, True), (_THEN, False)):
        for phrase in phrases:
            if tuple(words[k : k + len(phrase)]) == phrase and _opens_clause(words, breaks, k, phrase):
                return len(phrase), reverse
    if words[k] in _FIRST and (k == 0 or breaks[k] or words[k - 1] in {"okay", "ok", "so", "now", "and"}):
        return 1, False
    if words[k] in _SUBORDINATE and k > 0 and k + 1 < len(words):
        after = words[k + 1]
        if after in _SUBJECT_PRONOUNS:
            return 2, words[k] == "after"
        if after.endswith("ing") and after in VERBS:
            return 1, words[k] == "after"
    if words[k] == "after" and k == 0 and len(words) > 1 and words[1].endswith("ing"):
        return 1, False
    return None


def _opens_clause(words: list[str], breaks: list[bool], k: int, phrase: tuple[str, ...]) -> bool:
    """Whether an ordering word at `k` starts a clause (not "next to", not "the second duck")."""
    after = words[k + len(phrase) : k + len(phrase) + 1]
    if phrase == ("next",) and after in (["to"], ["of"]):
        return False
    if phrase[0] in {"second", "third"}:
        return (k == 0 or breaks[k]) and (not after or breaks[k + 1])
    return True


def _read_clause(sentence: str, clause: str, moved: str | None, backend: ParserBackend,
                 several: bool) -> list[SequencedGoal]:
    words = [token for token, _, _ in tokenize_with_offsets(clause)]
    negation = next((w for w in words if w in _NEGATIONS), None)
    if negation is not None:  # named by its own part ("but do not put the ball on the book")
        parts = re.split(r",|;|\band\b|\bor\b", clause)
        part = next((p for p in parts if set(_words(p)) & _NEGATIONS), clause).strip()
        raise UnsupportedInstructionError(sentence, "negated", part)
    try:
        parses = parse_all(clause, backend)
    except NegatedRelationError as error:
        raise UnsupportedInstructionError(sentence, "negated", clause) from error
    except ParseError as error:
        resolved = _with_antecedent(clause, moved)
        if resolved is None:
            if not several:
                raise
            raise ClauseError(sentence, clause, error.reason) from error
        try:
            parses = parse_all(resolved, backend)
        except ParseError as again:
            raise ClauseError(sentence, clause, again.reason) from again
    return [SequencedGoal(parsed.goal, clause, parsed) for parsed in parses]


def _words(text: str) -> list[str]:
    return [token for token, _, _ in tokenize_with_offsets(text)]


def _with_antecedent(clause: str, moved: str | None) -> str | None:
    """The clause with its pronoun for the moved object replaced by the object the clause before moved."""
    if moved is None:
        return None
    pronouns = "|".join(sorted(OBJECT_PRONOUNS & {"it", "this", "that", "one"}))
    replaced, count = re.subn(rf"\b({pronouns})\b", f"the {moved}", clause, count=1)
    return replaced if count else None
