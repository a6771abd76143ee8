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

from dataclasses import dataclass, replace

from narrated.config.choices import PARSER_BACKENDS, ParserBackend
from narrated.goals import RELATIONS, Goal
from narrated.language import lexicon
from narrated.language.relations import (
    CONTAINMENT_VERBS,
    DIRECTIONAL_PHRASES,
    POSSESSION_VERBS,
    RelationMatch,
    find_relations,
    match_relation,
)
from narrated.language.spacy_backend import parse_spacy, spacy_available
from narrated.language.tokenize import clause_breaks, tokenize
from narrated.language.types import (
    UNSURE,
    MultipleGoalsError,
    NegatedRelationError,
    NoGoalError,
    ParsedGoal,
    ParseError,
    Span,
    UnsupportedRelationError,
    UnsureParseError,
)

BACKENDS = PARSER_BACKENDS


def parse(sentence: str, backend: ParserBackend = "rule") -> ParsedGoal:
    """Parse a narration utterance into a goal and the token spans of its parts.

    Args:
        sentence: e.g. ``"I am placing the coca cola can on top of the book"``.
        backend: ``"rule"`` (default, no model), ``"spacy"`` (dependency parse; needs the ``spacy``
            extra), or ``"auto"`` (rule, then spaCy if installed when the rules fail or are unsure).

    Returns:
        The parse; e.g. ``.goal == Goal("coca cola can", "on", "book")``.

    Raises:
        MultipleGoalsError: the utterance states several goals ("put the cup in the box and the duck on
            the book"); its ``.goals`` are `parse_all`'s.
        NegatedRelationError: the relation is negated ("the cup is not in the box").
        NoGoalError: its relations say where something is or where someone goes ("pick up the block
            lying in the drawer", "walk to the counter left of the stove").
        UnsupportedRelationError: the relation is recognised but unsupported ("under", "next to", ...).
        ParseError: no subject, relation or object could be found; the message says which.
        ValueError: unknown backend.
    """
    goals = parse_all(sentence, backend)
    if len(goals) > 1:
        raise MultipleGoalsError(sentence, tuple(goals))
    return goals[0]


def parse_all(sentence: str, backend: ParserBackend = "rule") -> list[ParsedGoal]:
    """Every goal an utterance states, in its order: one for most narration, several for "put both the
    soup and the sauce in the basket" or "put the mug on the plate and the pudding right of the plate".

    Same arguments and errors as `parse`, except that several goals are returned, not refused. Only
    the rule backend reads several goals; spaCy's parse gives one.
    """
    if backend == "rule":
        return _parse_rule(sentence)
    if backend == "spacy":
        return [parse_spacy(sentence)]
    if backend == "auto":
        return _parse_auto(sentence)
    raise ValueError(f"unknown parser backend {backend!r}; choose one of {', '.join(BACKENDS)}")


def demonstration_goals(sentence: str, backend: ParserBackend = "rule") -> list[ParsedGoal]:
    """The goals a demonstration narrated by `sentence` may be labelled with: one per goal it states.

    Several goals label the same frames, one demonstration each ("put the apple and the pear in the
    basket": at the segment's end both hold, at its start neither), but only when each moves another object;
    one object given two places ("put the cup in the box, then on the book") is refused, since which of
    them holds at the end is not known. A goal the parser is unsure of refuses the whole utterance.

    Raises:
        UnsureParseError: a goal's confidence is below `UNSURE`.
        MultipleGoalsError: several goals move the same object.
        ParseError: as `parse_all`.
    """
    goals = parse_all(sentence, backend)
    unsure = [parsed for parsed in goals if parsed.confidence < UNSURE]
    if unsure:
        raise UnsureParseError(sentence, unsure[0])
    subjects = [parsed.goal.subject for parsed in goals]
    twice = next((subject for subject in subjects if subjects.count(subject) > 1), None)
    if twice is not None:
        places = "; ".join(f"{p.goal.relation} {p.goal.object}" for p in goals if p.goal.subject == twice)
        raise MultipleGoalsError(
            sentence,
            tuple(goals),
            f"it gives the {twice} {subjects.count(twice)} places at once ({places}), so which one holds at the "
            "end is not known; narrate one placement per utterance",
        )
    return goals


def parse_goal(sentence: str, backend: ParserBackend = "rule") -> Goal:
    """The goal of an utterance: ``parse(sentence, backend).goal``."""
    return parse(sentence, backend).goal


def _parse_auto(sentence: str) -> list[ParsedGoal]:
    """The rule backend; spaCy where the rules find nothing or are unsure (when spaCy is installed).

    An unsure rule parse that spaCy confirms (same head nouns and relation) becomes sure; one that spaCy
    contradicts stays unsure.
    """
    try:
        goals = _parse_rule(sentence)
    except (UnsupportedRelationError, NegatedRelationError, NoGoalError):
        raise  # refusals, not failures to find the phrases
    except ParseError:
        if not spacy_available():
            raise
        return [parse_spacy(sentence)]
    if len(goals) != 1 or goals[0].confidence >= UNSURE or not spacy_available():
        return goals
    try:
        other = parse_spacy(sentence)
    except ParseError:
        return goals
    (rule,) = goals
    agree = (rule.goal.relation, _head(rule.goal.subject), _head(rule.goal.object)) == (
        other.goal.relation,
        _head(other.goal.subject),
        _head(other.goal.object),
    )
    return [replace(rule, confidence=1.0 if agree else rule.confidence / 2, backend="auto")]


def _head(phrase: str) -> str:
    return phrase.split(" of ")[0].split()[-1]


# ------------------------------------------------------------------------------------------ rule backend


class _Words:
    """The tokens of a sentence with disfluencies removed, remembering each word's token index and
    whether punctuation comes before it (`breaks`)."""

    def __init__(self, sentence: str) -> None:
        self.sentence = sentence
        self.tokens = tokenize(sentence)
        punctuated = clause_breaks(sentence)
        kept = [(i, t) for i, t in enumerate(self.tokens) if t not in lexicon.DISFLUENCIES]
        for tag in lexicon.TRAILING_TAGS:
            if len(kept) > len(tag) and tuple(t for _, t in kept[-len(tag) :]) == tag:
                kept = kept[: -len(tag)]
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
    # Right after a placement verb or a preposition a noun is due, as after "the" ("put knife on cutting
    # board", "put can in pot", "put detergent in sink").
    due = previous in lexicon.PLACEMENT_VERBS or (previous in lexicon.PLACE_PREPOSITIONS and previous != "to")
    if word in lexicon.MODALS:
        # "can" is a noun inside a phrase ("the coca cola can"), a modal before a verb or pronoun.
        if word != "can" or following in lexicon.BASE_VERBS or following in lexicon.PRONOUNS:
            return False
        return np_started or previous in lexicon.DETERMINERS or due
    if match_relation(words, i) is not None:
        return False
    if word == "'s":
        # A possessive inside a noun phrase ("the mug 's handle", "sarah 's cup"), not "the cup 's on ...".
        return np_started and bool(following) and following not in lexicon.CLOSED
    if word in lexicon.PREDICATE_ADJECTIVES:
        return False
    if word not in lexicon.CLOSED:
        # An -ing word after a noun is a participle ("a kid skiing on the snow"), and so is an -ed word
        # that ends it ("the snow bundled in ..."; but "a grass covered field").
        if previous in lexicon.AUXILIARIES and len(word) > 4 and word.endswith(("ed", "ing")):
            return False  # "wine is displayed on", "the man is parasailing in"
        ends_phrase = not following or following in lexicon.CLOSED or match_relation(words, i + 1) is not None
        # "the blue measuring spoon" but "a kid skiing on the snow", "a man riding a horse"
        participle = _is_participle(word) or (word.endswith("ed") and len(word) > 4)
        return not (np_started and participle and ends_phrase)
    opened = np_started or previous in lexicon.NOUN_DETERMINERS or due
    if word in lexicon.POSITION_WORDS or (word in lexicon.VERBS and word.endswith(("ing", "ed"))):
        # "the left plate", "the back burner", "the sliding cabinet", "the grasped block"
        return opened and i + 1 < len(words) and _is_content(words, i + 1, np_started=True)
    if word in lexicon.NOUN_VERBS:
        # "the sink", "the toilet paper roll"; but a plural before it is its subject ("the cups stand ...").
        plural = (previous.endswith("s") and not previous.endswith("ss")) or previous in lexicon.IRREGULAR_PLURALS
        plural_before = np_started and plural
        return opened and not plural_before
    # "the sink", "a slice", "the clean plate", "2 slices": a verb form no verb would follow.
    verb_form = word in lexicon.VERBS and word not in lexicon.AUXILIARIES
    return verb_form and (
        previous in lexicon.NOUN_DETERMINERS
        or (previous in lexicon.NUMBERS and previous != "couple")  # "2 slices", but "a couple sits"
        or previous.isdigit()
        or due
    )


def _is_participle(word: str) -> bool:
    """Whether a word the lexicon does not know looks like a verb's -ing form ("parasailing")."""
    return len(word) > 5 and word.endswith("ing") and word not in lexicon.ING_NOUNS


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
        elif (
            words[j] == "of"
            and j > i
            and words[j - 1] not in lexicon.FRAMING_NOUNS
            and j + 1 < stop
            and _is_content(words, j + 1, np_started=True)
        ):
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
    With `breaks` a phrase ends at punctuation. A phrase that frames the scene ("a view of ...", "an
    image shows ...") or names no object ("this time") is passed over.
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
            last = words[end - 1]
            if all(w in lexicon.NUMBERS or w.isdigit() for w in words[i:end]):
                i = end  # "there are two on the table", "two of them": a number standing for things
                continue
            framing = last in lexicon.FRAMING_NOUNS and not strict
            if last in lexicon.ABSTRACT_NOUNS or framing or (unknown_verb and not strict):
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


@dataclass(frozen=True)
class _Reading:
    """One way to read a relation in the sentence: word spans (in `_Words.words`) of subject and object."""

    subject: tuple[int, int]
    match: RelationMatch
    obj: tuple[int, int]
    confidence: float = 1.0
    scene: bool = False  # a relation of something the subject is "with" ("a cat with a mouse in its mouth")


def _parse_rule(sentence: str) -> list[ParsedGoal]:
    text = _Words(sentence)
    words = text.words
    if not words:
        raise ParseError(sentence, "it has no words")
    matches = find_relations(words)
    readings: list[_Reading] = list(_containment(text, matches))
    filled = _filled(text)
    reasons = []
    for number, match in enumerate(matches):
        if any(reading.match == match for reading in readings):
            continue  # read by the containment ("a bathroom that has towels in a rack")
        following = matches[number + 1].start if number + 1 < len(matches) else len(words)
        attempt = _subject_relation_object(text, match, following)
        if isinstance(attempt, str):
            reasons.append(attempt)
        else:
            readings.extend(attempt)
    readings = [reading for reading in readings if _names_objects(text, reading)] or filled
    chosen = _goal_readings(text, readings)
    if not chosen:
        if not matches:
            raise ParseError(
                sentence, f"it names no spatial relation (say one of: {', '.join(RELATIONS)}, or a synonym)"
            )
        if readings:
            thing = text.phrase(*readings[0].subject)
            raise NoGoalError(sentence, f"it says where the {thing} is or where someone goes, not where it should go")
        raise ParseError(sentence, "; ".join(reason for reason in reasons if reason) or "no object after its relation")
    live = [reading for reading in chosen if not _is_negated(text, reading)]
    if not live:
        raise NegatedRelationError(sentence, chosen[0].match.name)
    if not live[0].match.supported:
        raise UnsupportedRelationError(sentence, live[0].match.name)
    return [
        ParsedGoal(
            goal=Goal(text.phrase(*reading.subject), reading.match.relation, text.phrase(*reading.obj)),
            tokens=tuple(text.tokens),
            subject_span=text.span(*reading.subject),
            relation_span=text.span(reading.match.start, reading.match.end),
            object_span=text.span(*reading.obj),
            backend="rule",
            confidence=round(reading.confidence, 3),
        )
        for reading in live
        if reading.match.supported
    ]


def _goal_readings(text: _Words, readings: list[_Reading]) -> list[_Reading]:
    """The readings that state goals: the first goal, and the ones stated beside it.

    A relation whose clause is about taking, opening or going somewhere is no goal ("pick up the bowl next
    to the plate and place it on the plate"); one that says where the object is now gives way to a goal
    ("the block that is on the table"), but is the goal when there is no other (a description). A later
    relation is a second goal when a new clause or a comma opens it ("put the mug on the plate and the
    pudding to the right of the plate"; "on the shelf, to the left of the vase"), not when it describes the
    object before it ("on the shelf left of the vase"); several subjects of one relation are one goal each.
    """
    kinds = [_background(text, reading) for reading in readings]
    goals = [reading for reading, kind in zip(readings, kinds, strict=True) if kind is None]
    if not goals:
        sources = [reading for reading, kind in zip(readings, kinds, strict=True) if kind == "source"]
        # The subject's own description before a relation of what it is "with" ("a dog with a stick in its
        # mouth sitting on the porch" → dog on porch).
        sources = [r for r in sources if not r.scene] or sources
        goals = [replace(reading, confidence=reading.confidence * 0.8) for reading in sources]
    if not goals:
        return []
    goals = _moved_on(text, goals)
    first = goals[0]
    chosen = [reading for reading in goals if reading.match == first.match]
    for reading in goals:
        if reading.match.start <= first.match.start or any(reading.match == c.match for c in chosen):
            continue
        previous = chosen[-1]
        describes_previous = reading.match.start == previous.obj[1] and not text.breaks[reading.match.start]
        new_clause = text.clause_start(reading.match.start) != text.clause_start(first.match.start)
        gapped = _gapped_subject(text, previous.obj[1], reading.match.start)
        if gapped is not None:
            # "put the cup in the box and the duck on the book": as sure as the goal whose verb it shares
            chosen.append(replace(reading, subject=gapped, confidence=previous.confidence))
        elif not describes_previous and (new_clause or text.breaks[reading.match.start]):
            chosen.extend(c for c in goals if c.match == reading.match)
    return chosen


def _moved_on(text: _Words, goals: list[_Reading]) -> list[_Reading]:
    """The goals without those that say where a thing is fetched from before a later clause places it: in
    "get the mug on the table and place it on the shelf" the table is where the mug was. A first clause
    that places it ("put the cup in the box, then put it on the book") stays a goal."""
    words = text.words

    def places(start: int, stop: int) -> bool:
        return any(word in lexicon.PLACEMENT_VERBS for word in words[start:stop])

    kept = []
    for number, reading in enumerate(goals):
        clause = text.clause_start(reading.match.start)
        later = [
            other
            for other in goals[number + 1 :]
            if other.subject == reading.subject and text.clause_start(other.match.start) > clause
        ]
        if later and not places(clause, reading.match.start):
            other_clause = text.clause_start(later[0].match.start)
            if places(other_clause, later[0].match.start):
                continue
        kept.append(reading)
    return kept or goals


def _gapped_subject(text: _Words, start: int, relation_start: int) -> tuple[int, int] | None:
    """The noun phrase of "... and the duck on the book" between a goal's object and the next relation."""
    words = text.words
    if start >= relation_start or words[start] != "and":
        return None
    phrase = _first_noun_phrase(words, start + 1, relation_start, strict=True)
    if isinstance(phrase, str) or phrase[1] != relation_start:
        return None
    return phrase


def _names_objects(text: _Words, reading: _Reading) -> bool:
    """Whether a reading relates two things: not "on a sunny day", "in all directions", or a person "in an
    orange shirt"."""
    words = text.words
    object_head = words[reading.obj[1] - 1]
    wearer = {words[reading.subject[1] - 1], words[reading.match.start - 1] if reading.match.start else ""}
    if object_head in lexicon.NON_OBJECT_NOUNS or object_head in lexicon.FRAMING_NOUNS:
        return False  # "on a sunny day", "in this photo"
    if object_head == "other" and words[reading.obj[0] - 1] == "each":
        return False  # "stack blocks on top of each other"
    placed = words[reading.obj[0] : reading.obj[1] - 1]
    person = bool(wearer & lexicon.PERSON_NOUNS)
    if reading.match.relation == "in" and person and (
        object_head in lexicon.CLOTHES or all(w in lexicon.COLOURS or w == "and" for w in placed + [object_head])
    ):
        return False  # a person "in an orange shirt", "in a white halter top", "dressed in black and brown"
    if object_head in lexicon.REGION_NOUNS and reading.match.relation in ("on", "in"):
        # "on the far edge", "in the back corner": a place with no object named; but "the stove top"
        return not all(w in lexicon.POSITION_WORDS or w in {"near", "hand"} for w in placed)
    # "a man talking on the phone", "a woman singing into a microphone"
    return not (reading.match.relation in ("on", "in") and object_head in lexicon.PHONES and person)


def _is_negated(text: _Words, reading: _Reading) -> bool:
    """Whether the relation's own clause negates it before it: "the cup is not in the box", "don't put the
    duck behind the bowl", "the duck is no longer behind the bowl"."""
    words = text.words
    start = text.clause_start(reading.match.start)
    return any(word in lexicon.NEGATIONS for word in words[start : reading.match.start])


def _subject_relation_object(text: _Words, match: RelationMatch, following: int) -> list[_Reading] | str:
    """Subject before the relation and object after it; or, for a fronted relation, the reverse.

    Several subjects joined by "and" ("put both the soup and the sauce in the basket") give one reading
    each. An object named by "it" or left out ("put the bowl in it", "put the bowl inside") is the thing
    named before the clause ("open the drawer and put the bowl in it" → drawer), or for "X with Y on it"
    the X.
    """
    words = text.words
    name = " ".join(words[match.start : match.end])
    confidence = 1.0
    obj = _first_noun_phrase(words, match.end, following, strict=True)
    subject = _subject_before(text, match.start)
    if isinstance(subject, tuple) and subject[2] < 1.0:
        confidence *= subject[2]
    if isinstance(obj, str) and words[match.end : match.end + 1] in (["it"], ["them"]):
        scene = _scene_with(text, match)
        if scene is not None:
            return [_Reading(scene[0], match, scene[1], 0.9)]
    if isinstance(obj, str):
        referent = _left_out_object(text, match, subject) if isinstance(subject, tuple) else None
        if referent is None:
            return f"{name!r}: {obj}"
        obj, confidence = referent, confidence * 0.8
    if match.relation in ("on", "in"):
        owner = _region_owner(text, obj)
        if owner is not None and (match.relation == "on" or words[owner[1] - 1] in lexicon.SURFACE_NOUNS):
            obj, match = owner, replace(match, relation="on", name="on")  # "in the back corner of the table"
        elif owner is not None:
            obj = owner  # "in the back of the van", "in the middle of the room"
    if isinstance(subject, str):
        # "into the bowl goes the orange": the subject comes after the object.
        fronted = all(word in lexicon.ADVERBS for word in words[: match.start])
        after = _first_noun_phrase(words, obj[1], len(words), strict=False) if fronted else subject
        if isinstance(after, str):
            return f"{name!r}: nothing before it names the object that moves"
        return [_Reading(after, match, obj, confidence * 0.9)]
    held = _held_with(text, match, obj)
    if held is not None:
        return [_Reading(held, match, obj, confidence * 0.9, scene=True)]  # "a cat with a mouse in its mouth"
    subjects = _coordinated(text, subject[:2], match.start)
    # Other noun phrases between the subject and its relation make the subject a guess ("couple with odd
    # expressions with object in their mouths").
    between = _noun_phrases(text, max(subjects[-1][1], text.clause_start(match.start)), match.start)
    confidence *= 0.7 ** len(between)
    objects = [obj, *_joined_objects(text, obj, following)]
    return [_Reading(span, match, thing, confidence) for span in subjects for thing in objects]


#: Possessives that make the object a part of the thing named before ("in its mouth", "on his lap").
_POSSESSIVES = frozenset({"its", "his", "her", "their", "my", "your", "our"})


def _held_with(text: _Words, match: RelationMatch, obj: tuple[int, int]) -> tuple[int, int] | None:
    """Y of "X with Y <relation> its Z": the relation places Y on a part of X, so Y is what it locates."""
    words = text.words
    if obj[0] == 0 or words[obj[0] - 1] not in _POSSESSIVES:
        return None
    phrases = [p for p in _noun_phrases(text, text.clause_start(match.start), match.start) if p[1] == match.start]
    if not phrases:
        return None
    before = phrases[-1][0] - 1
    while before >= 0 and (words[before] in lexicon.DETERMINERS or words[before] in lexicon.NUMBERS):
        before -= 1
    return phrases[-1] if before > 0 and words[before] == "with" else None


def _joined_objects(text: _Words, obj: tuple[int, int], following: int) -> list[tuple[int, int]]:
    """Objects joined by a bare "and" to the one after a command's relation, ending its clause: "place the toy
    on the cloth and fork" → cloth, fork (not "... on the cloth and the duck on the book", a second goal, nor
    "... in the bowl and the pear", which may be the pear's goal too)."""
    words = text.words
    first = next((w for w in words if w not in lexicon.ADVERBS), "")
    if first not in lexicon.BASE_VERBS or first not in lexicon.VERBS:
        return []  # a description: "a cat on a couch and a dog" names no second place
    joined, end = [], obj[1]
    while end < following and words[end] == "and" and not text.breaks[end]:
        nxt = _first_noun_phrase(words, end + 1, following, strict=True)
        if isinstance(nxt, str) or nxt[0] != end + 1:
            break  # "... in the bowl and the pear" may be the pear's goal too: not read
        rest = words[nxt[1] : nxt[1] + 1]
        if nxt[1] < len(words) and not text.breaks[nxt[1]] and rest[0] not in lexicon.CLAUSE_LINKS:
            break  # something goes on after it: a verb, a relation ("and the duck on the book")
        joined.append(nxt)
        end = nxt[1]
    return joined


def _region_owner(text: _Words, obj: tuple[int, int]) -> tuple[int, int] | None:
    """The object whose part a region names: "the left edge of the table", "the upper right corner of
    table", "the green object 's left side" → table, table, green object; None if it is no region."""
    words = text.words
    phrase = words[obj[0] : obj[1]]
    if "of" in phrase:
        k = obj[0] + phrase.index("of")
        return (k + 1, obj[1]) if words[k - 1] in lexicon.REGION_NOUNS else None
    if all(word in lexicon.POSITION_WORDS for word in phrase) and words[obj[1] : obj[1] + 1] == ["of"]:
        owner = _first_noun_phrase(words, obj[1] + 1, len(words), strict=True)  # "the bottom left of the table"
        return owner if isinstance(owner, tuple) else None
    if phrase[-1] not in lexicon.REGION_NOUNS:
        return None
    if "'s" in phrase:
        return (obj[0], obj[0] + phrase.index("'s"))
    if words[obj[1] : obj[1] + 1] == ["of"]:
        owner = _first_noun_phrase(words, obj[1] + 1, len(words), strict=True)
        return owner if isinstance(owner, tuple) else None
    return None


def _scene_with(text: _Words, match: RelationMatch) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """Subject and object of "a Y with an X <relation> it" (X, Y), or None."""
    words = text.words
    phrases = [phrase for phrase in _noun_phrases(text, 0, match.start) if phrase[1] <= match.start]
    if len(phrases) < 2 or phrases[-1][1] != match.start:
        return None
    before = phrases[-1][0] - 1
    while before >= 0 and (words[before] in lexicon.DETERMINERS or words[before] in lexicon.NUMBERS):
        before -= 1
    if before < 0 or words[before] != "with":
        return None
    return phrases[-1], phrases[-2]


def _left_out_object(text: _Words, match: RelationMatch, subject: tuple[int, int, float]) -> tuple[int, int] | None:
    """What "it" after a relation, or a relation with nothing after it, stands for; None if nothing."""
    words = text.words
    after = words[match.end : match.end + 1]
    if after and after[0] not in {"it", "them"} and not text.breaks[match.end]:
        return None
    start = subject[0]
    if start >= 1 and words[start - 1] == "with":
        # "a plate with food on it", "a Y with an X behind it"
        before = [phrase for phrase in _noun_phrases(text, 0, start - 1) if phrase[1] <= start - 1]
        return before[-1] if before else None
    clause = text.clause_start(match.start)
    before = [phrase for phrase in _noun_phrases(text, 0, clause) if phrase[1] <= clause]
    if len(before) > 1 and "of" in words[before[-2][1] : before[-1][0]]:
        return before[-2]  # "open the top drawer of the cabinet and put the bowl in it" → drawer
    return before[-1] if before else None


def _coordinated(text: _Words, subject: tuple[int, int], stop: int) -> list[tuple[int, int]]:
    """The subject and the noun phrases joined to it by "and" right before the relation at `stop`."""
    words = text.words
    subjects, end = [subject], subject[1]
    while end < stop and words[end] == "and":
        nxt = _first_noun_phrase(words, end + 1, stop, strict=True, breaks=text.breaks)
        if isinstance(nxt, str) or any(w not in lexicon.DETERMINERS for w in words[end + 1 : nxt[0]]):
            break
        subjects.append(nxt)
        end = nxt[1]
    between = words[end:stop]
    if len(subjects) > 1 and all(
        w in lexicon.VERBS or w in lexicon.ADVERBS or w in lexicon.DESCRIPTION_WORDS or w.endswith("ed")
        for w in between
    ):
        return subjects  # "snacks and wine are displayed on the table"
    return [subject]


def _subject_before(text: _Words, relation_start: int) -> tuple[int, int, float] | str:
    """The object that moves, named before the relation, and how sure that is.

    The first noun phrase of the relation's own clause ("walk to the sink and put the sponge in the
    sink" → sponge); if that clause names it with a pronoun, the object the pronoun stands for ("take the
    book and put it in the oven" → book); else the first noun phrase of the sentence.
    """
    words = text.words
    start = text.clause_start(relation_start)
    if start > 0:
        subject = _first_noun_phrase(words, start, relation_start, strict=False, breaks=text.breaks)
        if not isinstance(subject, str):
            return (*_moved_object(text, subject, relation_start), 1.0)
        if any(word in lexicon.OBJECT_PRONOUNS for word in words[start:relation_start]):
            antecedent = _antecedent(text, start)
            if antecedent is not None:
                return (*antecedent, 0.9)
    subject = _first_noun_phrase(words, 0, relation_start, strict=False, breaks=text.breaks)
    if isinstance(subject, str):
        return subject
    return (*_moved_object(text, subject, relation_start), 1.0 if start == 0 else 0.8)


def _moved_object(text: _Words, subject: tuple[int, int], relation_start: int) -> tuple[int, int]:
    """The object a placement verb after the subject moves, if it names one before the relation ("the robot
    arm pushing the cube behind the mug", "the robot is placing the cube in the box" → cube); else the
    subject."""
    words = text.words
    k = subject[1]
    while k < relation_start and (words[k] in lexicon.AUXILIARIES or words[k] in lexicon.ADVERBS):
        k += 1
    if k >= relation_start or words[k] not in lexicon.PLACEMENT_VERBS or text.breaks[k]:
        return subject
    moved = _first_noun_phrase(words, k + 1, relation_start, strict=True)
    return moved if isinstance(moved, tuple) and moved[1] == relation_start else subject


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
    handled, place = [], False
    for start, end in _noun_phrases(text, 0, stop):
        before = start - 1
        while before >= 0 and (words[before] in lexicon.DETERMINERS or words[before] in lexicon.NUMBERS):
            before -= 1
        # "between the plate and the ramekin": a phrase joined by "and" is what the one before it is.
        if before < 0 or words[before] not in {"and", "or"}:
            place = before >= 0 and (words[before] in lexicon.PLACE_PREPOSITIONS or before + 1 in relation_ends)
        if not place:
            handled.append((start, end))
    return handled[-1] if handled else None


def _background(text: _Words, reading: _Reading) -> str | None:
    """Why a relation is not where the subject should go, or None when it may be.

    ``"elsewhere"``: its clause is about taking, opening, cleaning or going somewhere ("pick up the bowl
    next to the plate", "turn on the lamp that is on the desk", "move to the island in front of the
    sink"). ``"source"``: it says where the subject is or comes from: "out of" / "away from", a "there is"
    clause, or a description after the noun phrase right before it ("the block that is on the table",
    "the red block lying on the table").
    """
    match = reading.match
    if reading.scene:
        return "source"  # the goal only when the subject has no relation of its own
    if _clause_verb_is_elsewhere(text, match):
        return "elsewhere"
    before = match.start - 1
    while before >= 0 and text.words[before] in lexicon.DETERMINERS:
        before -= 1
    if before >= 0 and text.words[before] == "from":
        return "elsewhere"  # "slide the towel from the left side of the counter to the right"
    if match.name in {"outside", "away from"}:
        return "source"
    words = text.words
    start = text.clause_start(match.start)
    if words[start : start + 2] in (["there", "is"], ["there", "'s"], ["there", "are"]):
        return "source"  # "there is a knife on the counter, put it in the drawer"
    before = [phrase for phrase in _noun_phrases(text, start, match.start) if phrase[1] <= match.start]
    if not before:
        return None
    between = words[before[-1][1] : match.start]
    if bool(between) and between[0] in lexicon.DESCRIPTION_WORDS and len(between) <= 3:
        return "source"
    verb_before = any(w in lexicon.VERBS for w in words[start : reading.subject[0]])
    if reading.subject[1] == match.start and not verb_before and _verb_follows(text, reading.obj[1]):
        return "source"  # "the bottle next to the lamp goes into the bag"
    return None


def _verb_follows(text: _Words, start: int) -> bool:
    """Whether the words from `start` go on with a finite verb before the next relation ("... goes into",
    "... is now behind"), not a participle ("a bunch of carrots on a knife sitting on a board")."""
    words = text.words
    for k in range(start, len(words)):
        word = words[k]
        if text.breaks[k] or word in lexicon.CLAUSE_LINKS or match_relation(words, k) is not None:
            return False
        if word in lexicon.AUXILIARIES or word in lexicon.MODALS:
            return True
        if word in lexicon.VERBS and not word.endswith("ing") and word not in lexicon.DESCRIPTION_WORDS:
            return not _is_content(words, k, np_started=False)
        if word not in lexicon.ADVERBS:
            return False
    return False


def _clause_verb_is_elsewhere(text: _Words, match: RelationMatch) -> bool:
    """Whether the last verb that governs the relation's clause takes, opens, cleans or travels: the verbs
    before it in its clause, or for a fronted relation ("in the slider grasp the red block") the ones
    after it. A placement verb after such a verb undoes it ("go put the cup on the plate")."""
    words = text.words
    if " ".join(words[match.start : match.end]) in DIRECTIONAL_PHRASES:
        return False
    start = text.clause_start(match.start)
    span = range(start, match.start)

    def has_verb(indices: range) -> bool:
        return any(words[k] in lexicon.VERBS and words[k] not in lexicon.AUXILIARIES for k in indices)

    if not has_verb(span):
        stop = next((k for k in range(match.end, len(words)) if text.breaks[k]), len(words))
        span = range(match.end, stop)
        if not has_verb(span) and start > 0:
            span = range(text.clause_start(start - 1), start)  # "turn on the lamp, on the edge of the desk"
    in_phrases = _phrase_words(words)
    elsewhere = False
    for k in span:
        word = words[k]
        if word not in lexicon.VERBS or word in lexicon.AUXILIARIES or k in in_phrases:
            continue  # not a verb here ("the black cutting board")
        # "a suitcase is open with ...", but "a man is walking down ..."
        adjective = k > 0 and words[k - 1] in lexicon.AUXILIARIES and not word.endswith("ing")
        close_by = word == "close" and words[k + 1 : k + 2] in (["to"], ["together"], ["by"])
        if word in lexicon.NON_GOAL_VERBS and not adjective and not close_by:
            elsewhere = True
        elif word in lexicon.TRAVEL_VERBS and words[k + 1 : k + 2] in (["towards"], ["toward"]):
            elsewhere = True  # "go towards the block in the drawer"
        elif word in lexicon.TRAVEL_VERBS and words[k + 1 : k + 2] == ["to"] and match_relation(words, k + 1) is None:
            elsewhere = True  # "move to the drawer", not "goes to the left of the mug"
        elif word not in lexicon.DESCRIPTION_WORDS:
            elsewhere = False
    return elsewhere


def _phrase_words(words: list[str]) -> set[int]:
    """Indices of the words inside noun phrases (so a verb form there is a noun or modifier)."""
    inside, i = set(), 0
    while i < len(words):
        if _is_content(words, i, np_started=False):
            end = _noun_phrase_at(words, i, len(words))
            inside.update(range(i, end))
            i = end
        else:
            i += 1
    return inside


#: "X filled with Y" → Y in X; "X topped with Y" → Y on X.
_FILLED = {
    ("filled", "with"): "in",
    ("full", "of"): "in",
    ("stuffed", "with"): "in",
    ("topped", "with"): "on",
    ("loaded", "with"): "on",
    ("covered", "with"): "on",
    ("piled", "with"): "on",
}


_FILL_VERBS = frozenset({"fill", "fills", "refill", "refills"})


def _filled(text: _Words) -> list[_Reading]:
    """ "a vase filled with flowers", "a bowl full of food", "a plate loaded with broccoli and cauliflower":
    read only when the sentence names no other relation ("a dessert topped with cream sits on a table")."""
    words = text.words
    for i in range(len(words) - 1):
        if words[i] in _FILL_VERBS:  # "fill the bowl with water"
            container = _first_noun_phrase(words, i + 1, len(words), strict=True)
            if isinstance(container, str) or words[container[1] : container[1] + 1] != ["with"]:
                continue
            contents = _first_noun_phrase(words, container[1] + 1, len(words), strict=True)
            if isinstance(contents, str):
                continue
            match = RelationMatch(container[1], container[1] + 1, "in", "in")
            return [_Reading(span, match, container, 0.9) for span in _coordinated(text, contents, len(words))]
        relation = _FILLED.get((words[i], words[i + 1]))
        if relation is None or i == 0:
            continue
        # The container is the thing right before ("a woman holding a tray full of drinks" → the tray).
        before = [p for p in _noun_phrases(text, 0, i) if p[1] <= i]
        contents = _first_noun_phrase(words, i + 2, len(words), strict=True)
        if not before or words[before[-1][1] - 1] in lexicon.PERSON_NOUNS or isinstance(contents, str):
            continue
        match = RelationMatch(i, i + 2, relation, relation)
        return [_Reading(span, match, before[-1], 0.9) for span in _coordinated(text, contents, len(words))]
    return []


def _containment(text: _Words, matches: list[RelationMatch]) -> list[_Reading]:
    """ "the bowl (now) holds the orange" → orange in bowl; "the book has the can on it" → can on book;
    "a bathroom that has towels in a rack" → towels in rack. A person holding something is no
    containment."""
    words = text.words
    for i, word in enumerate(words):
        if word not in CONTAINMENT_VERBS and word not in POSSESSION_VERBS:
            continue
        container = _first_noun_phrase(words, 0, i, strict=False)
        if isinstance(container, str) or words[container[1] - 1] in lexicon.PERSON_NOUNS:
            continue
        contents = _first_noun_phrase(words, i + 1, len(words), strict=True)
        if isinstance(contents, str):
            continue
        trailing = [m for m in matches if m.start == contents[1]]
        if trailing:
            inner = _first_noun_phrase(words, trailing[0].end, len(words), strict=True)
            if not isinstance(inner, str):
                return [_Reading(contents, trailing[0], inner, 0.9)]  # "has towels in a rack"
        rest = words[trailing[0].end :] if trailing else words[contents[1] :]
        if any(w not in lexicon.ADVERBS and w not in lexicon.PRONOUNS for w in rest):
            continue
        if trailing:
            relation = trailing[0]
        elif word in CONTAINMENT_VERBS:
            relation = RelationMatch(i, i + 1, "in", "in")
        else:
            continue
        return [_Reading(contents, relation, container, 0.9)]
    return []
