"""Closed word classes the rule parser uses to find where noun phrases begin and end.

A noun phrase ("the small red cube") is a run of content words; everything listed here ends one.
The verb list is what narrators say while moving things; a verb missing from it can be glued onto a
subject ("the orange wobbles in the bowl" → subject "orange wobbles"), which the spaCy backend avoids.
"""

from __future__ import annotations


def _inflect(base: str, *irregular: str) -> set[str]:
    """Base, -s, -ing and -ed forms of a verb (plus any irregular ones given)."""
    forms = {base, *irregular}
    if base.endswith(("s", "sh", "ch", "x", "z", "o")):
        forms.add(base + "es")
    elif base.endswith("y") and base[-2:-1] not in "aeiou":
        forms.add(base[:-1] + "ies")
    else:
        forms.add(base + "s")
    if base.endswith("ie"):
        forms.add(base[:-2] + "ying")
    elif base.endswith("e") and not base.endswith("ee"):
        forms.update({base[:-1] + "ing", base + "d"})
    else:
        doubled = (
            len(base) >= 3
            and base[-1] not in "aeiouwxy"
            and base[-2] in "aeiou"
            and base[-3] not in "aeiou"
            and len(base) <= 4
        )
        stem = base + base[-1] if doubled else base
        forms.update({stem + "ing", stem + "ed"})
    return forms


_VERBS: list[tuple[str, ...]] = [
    ("put",),
    ("place",),
    ("set",),
    ("move",),
    ("drop",),
    ("lay", "laid"),
    ("stack",),
    ("slide", "slid"),
    ("push",),
    ("bring", "brought"),
    ("take", "took", "taken"),
    ("carry", "carried"),
    ("position",),
    ("insert",),
    ("stick", "stuck"),
    ("pop",),
    ("toss",),
    ("throw", "threw", "thrown"),
    ("drag",),
    ("shift",),
    ("transfer", "transferring", "transferred"),
    ("lift",),
    ("pick",),
    ("grab",),
    ("nudge",),
    ("lower",),
    ("rest",),
    ("lie", "lay", "lain"),
    ("sit", "sat", "sitting"),
    ("stand", "stood"),
    ("go", "went", "gone"),
    ("land",),
    ("end",),
    ("belong",),
    ("stay",),
    ("get", "got", "gotten", "getting"),
    ("make", "made"),
    ("want",),
    ("need",),
    ("like",),
    ("try", "tried"),
    ("let",),
    ("see", "saw", "seen"),
    ("watch",),
    ("look",),
    ("keep", "kept"),
    ("do", "did", "done", "does"),
    ("arrange",),
    ("locate",),
    ("settle",),
    ("deposit",),
    ("park",),
    ("tuck",),
    ("shove",),
    ("plop",),
    ("dump",),
    ("stash",),
    ("return",),
    ("relocate",),
    ("reposition",),
    ("fit",),
    ("wind",),
    ("finish",),
    ("leave",),
    ("hold", "held"),
    ("be", "being", "been"),
    ("have", "has", "had", "having"),
    ("show",),
    ("start",),
    ("begin", "began"),
    ("continue",),
    ("come", "came"),
    ("turn",),
    ("sort",),
    ("hide", "hid", "hidden"),
    ("fill",),
]

#: Every verb form (placement verbs, motion verbs, copulas, auxiliaries).
VERBS: frozenset[str] = frozenset().union(*(_inflect(base, *rest) for base, *rest in _VERBS)) | {
    "is",
    "are",
    "was",
    "were",
    "am",
    "'s",
    "gonna",
    "wanna",
    "gotta",
    "ought",
}

#: Base forms after which "can" is a modal ("the cup can go ..."), not the noun ("the coca cola can").
BASE_VERBS: frozenset[str] = frozenset(base for base, *_ in _VERBS) | {"now", "also", "not", "then", "just"}

MODALS: frozenset[str] = frozenset(
    {"can", "could", "should", "must", "will", "would", "shall", "may", "might"}
)

DETERMINERS: frozenset[str] = frozenset(
    {
        "the",
        "a",
        "an",
        "this",
        "that",
        "these",
        "those",
        "my",
        "your",
        "our",
        "his",
        "her",
        "its",
        "their",
        "some",
        "another",
        "each",
        "every",
        "any",
        "yon",
    }
)

PRONOUNS: frozenset[str] = frozenset(
    {
        "i",
        "i'm",
        "i've",
        "i'll",
        "i'd",
        "you",
        "you're",
        "you'll",
        "you've",
        "we",
        "we're",
        "we'll",
        "we've",
        "let's",
        "it",
        "it's",
        "itself",
        "he",
        "she",
        "they",
        "them",
        "me",
        "us",
        "him",
        "there",
        "here",
        "there's",
        "here's",
        "that's",
        "what's",
        "one's",
        "someone",
        "everything",
        "something",
        "what",
        "where",
        "which",
        "who",
        "whom",
    }
)

#: Disfluencies: removed before parsing, wherever they are.
DISFLUENCIES: frozenset[str] = frozenset(
    {"um", "umm", "uh", "uhh", "uhm", "er", "erm", "ah", "hmm", "mm", "mhm"}
)

#: Discourse words and adverbs: never part of a noun phrase.
ADVERBS: frozenset[str] = frozenset(
    {
        "okay",
        "ok",
        "so",
        "alright",
        "well",
        "yeah",
        "yes",
        "and",
        "then",
        "next",
        "now",
        "finally",
        "first",
        "firstly",
        "lastly",
        "also",
        "just",
        "again",
        "please",
        "gently",
        "carefully",
        "slowly",
        "quickly",
        "simply",
        "really",
        "actually",
        "basically",
        "sure",
        "not",
        "already",
        "still",
        "once",
        "all",
        "way",
        "exactly",
        "directly",
        "neatly",
        "softly",
        "lightly",
        "right",
        "to",
        "up",
        "down",
        "away",
        "back",
        "about",
        "but",
        "or",
        "nor",
        "if",
        "when",
        "while",
        "after",
        "before",
        "until",
        "as",
        "since",
        "because",
        "how",
        "from",
        "with",
        "at",
        "by",
        "for",
        "off",
        "through",
        "across",
        "along",
        "of",
        "wait",
        "hey",
        "good",
        "great",
        "nice",
        "perfect",
        "there",
        "here",
        "too",
        "today",
        "quick",
        "like",
    }
)

#: Nouns that are not scene objects; a noun phrase ending in one is never a subject or object
#: ("this time, I put the cup ...").
ABSTRACT_NOUNS: frozenset[str] = frozenset(
    {
        "time",
        "thing",
        "things",
        "step",
        "moment",
        "way",
        "turn",
        "demo",
        "demonstration",
        "part",
        "task",
        "round",
        "one",
        "bit",
        "sure",
        "idea",
        "goal",
        "plan",
        "example",
        "minute",
        "second",
    }
)

#: Words that open the verb group after a subject ("the orange *should be* in the bowl").
CLOSED: frozenset[str] = VERBS | MODALS | DETERMINERS | PRONOUNS | ADVERBS
