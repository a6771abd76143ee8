"""Relation vocabulary of narration: the phrases that name each canonical relation, and the ones that
name a relation the system does not support.

Phrases are written as `tokenize` tokens joined by single spaces ("left-hand" is "left hand"). The
tables are plain dicts, so a user can read them, and `match_relation` finds the longest phrase at a
position, so "in front of" wins over "in" and "on top of" over "on".
"""

from __future__ import annotations

from dataclasses import dataclass

from narrated.goals import RELATIONS
from narrated.language import lexicon


def _side_phrases(side: str) -> list[str]:
    phrases = []
    for lead in ("", "to ", "to the ", "on ", "on the ", "at ", "at the ", "over to the ", "off to the "):
        for core in (side, f"{side} side", f"{side} hand side"):
            phrases.append(f"{lead}{core} of")
    return phrases


#: Phrase → canonical relation (one of `narrated.goals.RELATIONS`).
SUPPORTED_PHRASES: dict[str, str] = {
    **{
        phrase: "in"
        for phrase in (
            "in",
            "inside",
            "inside of",
            "into",
            "in to",
            "within",
            "held by",
            "contained by",
            "in the inside of",
        )
    },
    **{
        phrase: "on"
        for phrase in (
            "on",
            "onto",
            "on to",
            "upon",
            "atop",
            "on top of",
            "on the top of",
            "on top",
            "on the surface of",
            "onto the top of",
            "onto top of",
            "on to the top of",
            "to the top of",
            "up onto",
            "up on top of",
        )
    },
    **{
        phrase: "behind"
        for phrase in (
            "behind",
            "in back of",
            "at the back of",
            "to the back of",
            "at the rear of",
            "to the rear of",
            "round the back of",
            "around the back of",
            "on the back side of",
            "just behind",
            "right behind",
        )
    },
    **{
        phrase: "in front of"
        for phrase in (
            "in front of",
            "to the front of",
            "at the front of",
            "on the front side of",
            "just in front of",
            "right in front of",
            "out in front of",
            "ahead of",
        )
    },
    **{phrase: "left of" for phrase in _side_phrases("left")},
    **{phrase: "right of" for phrase in _side_phrases("right")},
}

#: Phrase → the relation's name, for relations that are recognised but not supported end to end.
UNSUPPORTED_PHRASES: dict[str, str] = {
    **{p: "under" for p in ("under", "underneath", "beneath", "underneath of", "below", "down below")},
    **{p: "above" for p in ("above", "over", "on top and above", "up above", "hovering over")},
    **{
        p: "next to"
        for p in (
            "next to",
            "beside",
            "besides",
            "alongside",
            "alongside of",
            "by the side of",
            "right next to",
            "just next to",
            "adjacent to",
        )
    },
    **{p: "on the side of" for p in ("on the side of", "at the side of", "to the side of")},
    **{p: "near" for p in ("near", "near to", "nearby", "close to", "close by", "closer to", "right by")},
    # "in the middle of the room" is a region of the room (in it), so only these name "between":
    **{p: "between" for p in ("between", "in between", "among", "amongst")},
    **{
        p: "opposite"
        for p in (
            "opposite",
            "opposite to",
            "opposite of",
            "across from",
            "on the other side of",
            "on the far side of",
        )
    },
    **{p: "against" for p in ("against", "leaning against", "up against")},
    **{p: "around" for p in ("around", "surrounding")},
    **{p: "outside" for p in ("outside", "outside of", "out of")},
    **{p: "away from" for p in ("away from", "far from", "far away from")},
    **{p: "at the bottom of" for p in ("at the bottom of", "on the bottom of")},
    **{p: "towards" for p in ("toward", "towards")},
}

#: Relation phrases that say where something goes, never where it is: with them a verb of taking is a
#: placement ("lift the cup onto the shelf", "take the apple on the table into the basket").
DIRECTIONAL_PHRASES: frozenset[str] = frozenset(
    {"into", "in to", "onto", "on to", "onto the top of", "onto top of", "on to the top of", "up onto"}
)

#: Verbs whose subject is the container and whose object the contents ("the bowl holds the orange").
CONTAINMENT_VERBS: frozenset[str] = frozenset(
    {"holds", "holding", "contains", "containing", "houses", "housing", "encloses", "enclosing"}
)

#: Verbs of possession that take the relation after the contents: "the book has the can on it".
POSSESSION_VERBS: frozenset[str] = frozenset({"has", "have", "having", "got", "gets"})

# Words after which a preposition is a place in the scene, not a relation between two objects:
# "the cup on the left goes ..." (no "of").
_PLACE_WORDS = frozenset({"left", "right", "middle", "center", "centre", "corner", "edge", "side", "end"})

# Words before "left" / "right" that make "right (side) of X" a region of X, not a relation to X.
_REGION_MODIFIERS = frozenset({"upper", "lower", "front", "back", "top", "bottom", "far", "near", "middle"})

_MAX_PHRASE = max(len(p.split()) for p in (*SUPPORTED_PHRASES, *UNSUPPORTED_PHRASES))

assert set(SUPPORTED_PHRASES.values()) == set(RELATIONS), "every canonical relation needs a phrase"


@dataclass(frozen=True)
class RelationMatch:
    """A relation phrase found in a token list.

    Attributes:
        start: index of its first token.
        end: index one past its last token.
        relation: the canonical relation, or None when it is unsupported.
        name: the canonical relation, or the unsupported relation's name (e.g. ``"next to"``).
    """

    start: int
    end: int
    relation: str | None
    name: str

    @property
    def supported(self) -> bool:
        return self.relation is not None


def match_relation(tokens: list[str], start: int) -> RelationMatch | None:
    """The longest relation phrase beginning at ``tokens[start]``, or None.

    A bare "in"/"on"/"at" followed by a place word ("on the left", "in the corner") is not a relation.
    """
    if start > 0 and tokens[start - 1] in _REGION_MODIFIERS and tokens[start] in {"left", "right"}:
        return None  # "the upper right side of the stove", "the front right of the table": a region
    for length in range(min(_MAX_PHRASE, len(tokens) - start), 0, -1):
        phrase = " ".join(tokens[start : start + length])
        if phrase in SUPPORTED_PHRASES:
            match = RelationMatch(start, start + length, SUPPORTED_PHRASES[phrase], SUPPORTED_PHRASES[phrase])
        elif phrase in UNSUPPORTED_PHRASES:
            match = RelationMatch(start, start + length, None, UNSUPPORTED_PHRASES[phrase])
        else:
            continue
        if length == 1 and _is_place(tokens, start + 1):
            return None
        return match
    return None


def _is_place(tokens: list[str], index: int) -> bool:
    if index < len(tokens) and tokens[index] == "the":
        index += 1
    if index >= len(tokens) or tokens[index] not in _PLACE_WORDS:
        return False
    following = tokens[index + 1] if index + 1 < len(tokens) else ""
    if following in {"of", "side", "hand"}:
        return False
    # "on the left plate": the place word modifies a noun, so the preposition relates two objects.
    names_object = following not in lexicon.CLOSED or following in lexicon.NOUN_VERBS
    return not (following and names_object and match_relation(tokens, index + 1) is None)


def find_relations(tokens: list[str]) -> list[RelationMatch]:
    """All non-overlapping relation phrases in `tokens`, left to right, longest first at each place."""
    matches, index = [], 0
    while index < len(tokens):
        match = match_relation(tokens, index)
        if match is None:
            index += 1
        else:
            matches.append(match)
            index = match.end
    return matches
