"""Closed word classes the rule parser uses to find where noun phrases begin and end.

A noun phrase ("the small red cube") is a run of content words; every word listed here ends one.
Words are `tokenize` tokens, so clitics stand alone ("'m", "'s", "n't"). The verb list is what
narrators say while moving things; a verb missing from it can be glued onto a subject ("the orange
wobbles in the bowl" → subject "orange wobbles"), which the spaCy backend avoids.
"""

from __future__ import annotations


def _words(text: str) -> frozenset[str]:
    return frozenset(text.split())


def _inflect(base: str, *irregular: str) -> set[str]:
    """Base, -s, -ing and -ed forms of a regular verb, plus the irregular forms given.

    A base written with a trailing ``!`` ("be!") is fully irregular: only the forms given are added
    (a regular -ed of "be" would make "bed" a verb).
    """
    if base.endswith("!"):
        return {base[:-1], *irregular}
    forms = {base, *irregular}
    if base.endswith(("s", "sh", "ch", "x", "z", "o")):
        forms.add(base + "es")
    elif base.endswith("y") and base[-2] not in "aeiou":
        forms.add(base[:-1] + "ies")
    else:
        forms.add(base + "s")
    if base.endswith("ie"):
        forms.add(base[:-2] + "ying")
    elif base.endswith("e") and not base.endswith("ee"):
        forms.update({base[:-1] + "ing", base + "d"})
    else:
        # Short consonant-vowel-consonant verbs double the last letter: drop → dropping, dropped.
        doubled = len(base) in (3, 4) and base[-1] not in "aeiouwxy" and base[-2] in "aeiou" and base[-3] not in "aeiou"
        stem = base + base[-1] if doubled else base
        forms.update({stem + "ing", stem + "ed"})
    return forms


# Base form, then irregular forms.
_VERB_TABLE = """
put; place; set; move; drop; lay laid; stack; slide slid; push; bring brought; take took taken; carry carried;
position; insert; stick stuck; pop; toss; throw threw thrown; drag; shift; transfer transferring transferred;
lift; pick; grab; nudge; lower; rest; lie lay lain; sit sat sitting; stand stood; go went gone; land; end;
belong; stay; get got gotten getting; make made; want; need; like; try tried; let; see saw seen; watch; look;
keep kept; do did done does doing; arrange; locate; settle; deposit; park; tuck; shove; plop; dump; stash; return;
relocate; reposition; fit; finish; leave; hold held; be! being been; have has had having; show; start;
begin began; continue; come came; turn; sort; hide hid hidden; fill; roll; fall fell fallen; tip; bounce;
give gave given; hand; load; store; fetch; swing swung; rotate; flip; balance; perch; wedge; squeeze; hang hung;
sink sank sunk; float; glide; tilt; scoot; wiggle; rearrange; pack; unpack; remove; lean; hover; say said; think;
walk; open; close; rinse; wash; clean; wipe; slice; cut; chop; cook; heat; cool; chill; grasp; find found; pull;
chuck; knock; pour; empty; stir; reach; approach; head; step; face; proceed; press; release; collect; gather;
clear; tidy; organize; organise; spin; seize; retrieve; hop; wander; follow; use; help; thank; mind; ensure; check;
examine;
run ran running; fly flew flown flies flying; jump; play; ride rode ridden; swim swam swum swimming; sleep slept;
relax; wait; talk; chat chatting chatted; smile; laugh; sing sang sung; eat ate eaten; read; wear wore worn; crawl;
climb; dance; pose; kneel knelt; lounge; nap napping napped; graze; roam; perform; stroll; hike; hug hugging hugged;
kiss; feed fed; gaze; stare; sunbathe; splash; dig digging dug; prepare; serve; admire; enjoy; travel; drive drove
driven; spread; stretch; peek; peer; glance; await; greet; listen; speak spoke spoken; pause; linger; huddle;
cuddle; lick; chew; bite bit bitten; sniff; lit; tread trod trodden; seat
"""
_VERB_BASES = [entry.split() for entry in _VERB_TABLE.replace("\n", " ").split(";") if entry.strip()]

#: Every verb form: placement and motion verbs, copulas, auxiliaries, clitic forms.
VERBS: frozenset[str] = frozenset().union(*(_inflect(base, *rest) for base, *rest in _VERB_BASES)) | _words(
    "is are was were am 's 're 'm 've 'll 'd n't gonna wanna gotta ought"
)

#: Base forms after which "can" is a modal ("the cup can go ..."), not the noun ("the coca cola can").
BASE_VERBS: frozenset[str] = frozenset(base for base, *_ in _VERB_BASES) | _words("now also not n't then just")

MODALS: frozenset[str] = _words("can could should must will would shall may might")

DETERMINERS: frozenset[str] = _words(
    "the a an this that these those my your our his her its their some another each every any such"
)

PRONOUNS: frozenset[str] = _words(
    "i you we it itself he she they them me us him there here that what where which who whom someone "
    "something everything anything"
)

#: Disfluencies: removed before parsing, wherever they are.
DISFLUENCIES: frozenset[str] = _words("um umm uh uhh uhm er erm ah hmm mm mhm")

#: Discourse words, adverbs, conjunctions and prepositions: never part of a noun phrase.
ADVERBS: frozenset[str] = _words(
    "okay ok so alright well yeah yes and then next now finally first firstly lastly also just again please "
    "gently carefully slowly quickly simply really actually basically sure not already still once all way "
    "possibly probably maybe perhaps anywhere somewhere everywhere alone together "
    "quietly safely firmly nicely properly loosely tightly securely upright partly partially slightly "
    "diagonally vertically horizontally directly immediately "
    "exactly directly neatly softly lightly right to up down away back about but or nor if when while after "
    "before until as since because how from with at by for off through across along of wait hey good great "
    "nice perfect there here too today quick like no hi hello thanks in on into onto inside upon atop behind under"
)

#: Nouns that are not scene objects; a noun phrase ending in one is never a subject or object
#: ("this time, I put the cup ...").
ABSTRACT_NOUNS: frozenset[str] = _words(
    "time thing things step moment way turn demo demonstration part task round one bit sure idea goal plan "
    "example minute second both same others"
)

#: Every closed-class word.
CLOSED: frozenset[str] = VERBS | MODALS | DETERMINERS | PRONOUNS | ADVERBS

#: Determiners after which a verb's base form is a noun or adjective ("the sink", "a slice", "the clean
#: plate"); "this", "that", "these", "those" and "her" are left out ("these go in the box").
NOUN_DETERMINERS: frozenset[str] = _words("the a an my your our his their its another each every some any")

#: Verbs that are also household nouns; inside a noun phrase they are nouns ("the toilet paper roll",
#: "the toy sink", "the tv stand").
NOUN_VERBS: frozenset[str] = _words(
    "sink roll stand watch hand end set stack rest slide pack lift store drop tip head face cut hold slice "
    "park stick step swing ride play walk run jump fly dance float return"
)

#: Words that name a place in the scene on their own ("on the left") and modify a noun before one ("on
#: the left plate", "the back burner", "the top drawer").
POSITION_WORDS: frozenset[str] = _words(
    "left right back front top bottom middle upper lower rear far inner outer center centre"
)

#: Number words before a noun ("two pencils", "2 slices of tomato").
NUMBERS: frozenset[str] = _words("one two three four five six seven eight nine ten several both few couple")

#: Auxiliaries and copulas, never nouns.
AUXILIARIES: frozenset[str] = _words(
    "is are was were am be being been 's 're 'm 've 'll 'd n't do does did have has had having gonna wanna gotta"
)

#: Colour words: "the yellow and white mug" is one noun phrase.
COLOURS: frozenset[str] = _words(
    "red orange yellow green blue purple pink brown black white gray grey silver gold golden beige tan cyan "
    "magenta violet navy dark light pale bright"
)

#: Words after which a new clause may start, when a verb or pronoun follows ("take the book and put it ...").
CLAUSE_LINKS: frozenset[str] = _words("and then so but or")

#: Pronouns that stand for an object named earlier ("take the book and put it in the oven").
OBJECT_PRONOUNS: frozenset[str] = _words("it them this that these those one")

#: Prepositions before a noun phrase that make it a place rather than the thing handled ("from the table").
PLACE_PREPOSITIONS: frozenset[str] = _words(
    "from to by off of at with for through across along into onto inside in on under behind near beside"
)

#: Verbs whose clause says where something is or where the narrator goes, never where an object should go:
#: a relation in their clause is not a goal ("pick up the bowl next to the plate", "turn on the lamp that
#: is on the desk", "walk to the counter left of the bread"). Base forms; `NON_GOAL_VERBS` has every form.
_NON_GOAL_BASES = (
    "pick grasp grab lift take remove fetch retrieve collect seize turn open close face walk head approach "
    "examine find reach wash rinse clean heat cool chill cook slice cut"
)
_IRREGULAR = {base: rest for base, *rest in _VERB_BASES}


def _forms(bases: str) -> frozenset[str]:
    """Every form of the verbs named (their irregular forms from the verb table, if it lists them)."""
    return frozenset().union(*(_inflect(base, *_IRREGULAR.get(base, ())) for base in bases.split()))


NON_GOAL_VERBS: frozenset[str] = _forms(_NON_GOAL_BASES)

#: Verbs that move an object: in "the robot arm pushing the cube behind the mug" the cube moves.
_PLACEMENT_BASES = (
    "put place set move drop lay stack slide push bring carry position insert stick pop toss throw drag shift "
    "transfer lower nudge tuck shove plop dump stash return relocate reposition deposit park load store hang "
    "hide squeeze wedge balance perch arrange roll tip flip hand give leave"
)
PLACEMENT_VERBS: frozenset[str] = _forms(_PLACEMENT_BASES)

#: Verbs of going somewhere: with "to" / "towards" after them ("move to the drawer") the narrator moves.
TRAVEL_VERBS: frozenset[str] = frozenset().union(*(_inflect(base) for base in ("move", "walk", "head", "step", "come")))
TRAVEL_VERBS = TRAVEL_VERBS | _words("go goes going went gone")

#: People: "a woman holding a cup" is no containment.
PERSON_NOUNS: frozenset[str] = _words(
    "man men woman women person people girl girls boy boys child children kid kids lady ladies guy guys baby "
    "player players couple family mother father son daughter cook chef skier surfer skateboarder rider "
    "someone he she they i you we adult adults teen teens teenager teenagers toddler toddlers worker workers "
    "officer officers policeman student students gentleman gentlemen friend friends pedestrian pedestrians "
    "athlete athletes musician musicians tourist tourists spectator spectators crowd dancer dancers swimmer "
    "swimmers biker bikers cyclist cyclists waiter waiters waitress waitresses"
)

#: Nouns a relation may name that are no object in the scene: "on a sunny day", "in all directions",
#: "on display".
NON_OBJECT_NOUNS: frozenset[str] = _words(
    "day days evening night morning afternoon manner direction directions display action way time distance "
    "background foreground half angle line row midair conversation"
)

#: Telephones and microphones: a person "on the phone" is calling, "into a microphone" singing.
PHONES: frozenset[str] = _words("phone phones cellphone cellphones telephone cell microphone microphones mic")

#: Clothes: a person "in an orange shirt" wears it.
CLOTHES: frozenset[str] = _words(
    "shirt shirts suit suits dress dresses jacket coat uniform uniforms clothes clothing outfit costume jeans "
    "pants sweater hoodie hat hats cap caps wetsuit shorts skirt top tops vest vests helmet helmets apron "
    "gear attire socks boots shoes gloves scarf blouse swimsuit bikini robe robes pajamas sweatshirt tuxedo "
    "sunglasses glasses mask overalls trunks leggings tank dresses gown jersey jerseys raincoat raincoats"
)

#: Parts of an object that name a place on it: "on the left edge of the table" puts a thing on the table,
#: and "on the bottom right" (no owner) names no object.
REGION_NOUNS: frozenset[str] = _words(
    "corner corners edge edges side sides center centre middle part section end top bottom front back surface"
)

#: Surfaces: a region of one named with "in" is still on it ("in the back corner of the table" → on table),
#: while a region of anything else keeps "in" ("in the back of the van" → in van).
SURFACE_NOUNS: frozenset[str] = _words(
    "table tables tabletop counter counters countertop desk floor ground shelf shelves stove stovetop board "
    "bench bed platform surface top"
)

#: Plural nouns that do not end in -s: "the people stand on the dock" (a verb follows them).
IRREGULAR_PLURALS: frozenset[str] = _words("people men women children feet geese mice teeth police cattle")

#: Condition tags some datasets append to an instruction (BridgeData V2: "put pear in bowl cardboardfence");
#: at the end of an utterance they are no words of it.
TRAILING_TAGS: tuple[tuple[str, ...], ...] = (("cardboardfence",), ("cardboard", "fence"), ("distractors",))

#: Nouns that frame a scene rather than being in it: "a view of a statue ...", "an image shows a cup ...".
FRAMING_NOUNS: frozenset[str] = _words(
    "view views photo photos photograph photographs picture pictures image images closeup shot scene snapshot"
)

#: Words that negate a relation: "the cup is not in the box", "the duck is no longer behind the bowl".
NEGATIONS: frozenset[str] = _words("not n't never no nowhere")

#: Words that open a description of where an object already is: "the block that is on the table",
#: "the red block lying on the table".
DESCRIPTION_WORDS: frozenset[str] = _words(
    "that which who lying sitting standing resting located kept stored hanging found placed"
)

#: Nouns ending in -ing: inside a noun phrase they are its head, not a participle ("the salad dressing").
ING_NOUNS: frozenset[str] = _words(
    "dressing pudding building ceiling painting clothing ring string thing wing railing icing filling stuffing "
    "bedding seasoning frosting topping evening morning wedding awning siding lining spring sling earring "
    "stocking stockings ceiling sibling dumpling pudding frosting"
)

#: Adjectives that follow a copula or verb and are never part of a noun phrase ("getting ready to ...").
PREDICATE_ADJECTIVES: frozenset[str] = _words("ready able excited happy busy")
