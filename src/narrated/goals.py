"""The shared vocabulary of spatial goals: relation names and the `Goal` dataclass.

Every stage speaks in these terms: the simulator's ground-truth rule returns relation names from
`RELATIONS`, the parser turns an utterance into a `Goal`, the reward detector scores a `Goal`, and a
policy is instructed with one.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The viewer-relative relations (see `narrated.sim.relations`), in the order of `RELATIONS`.
DIRECTIONAL: tuple[str, ...] = ("behind", "in front of", "left of", "right of")
#: Canonical spatial relations supported end to end, in a fixed order (used as class indices).
RELATIONS: tuple[str, ...] = ("in", "on", *DIRECTIONAL)

#: Relations that are each other's mirror image (subject and object swapped).
INVERSE_RELATION: dict[str, str] = {
    "behind": "in front of",
    "in front of": "behind",
    "left of": "right of",
    "right of": "left of",
}


@dataclass(frozen=True)
class Goal:
    """A spatial goal: `subject` should stand in `relation` to `object`.

    Attributes:
        subject: noun phrase of the object to move, e.g. ``"duck"`` or ``"small red cube"``.
        relation: one of `RELATIONS`.
        object: noun phrase of the reference object, e.g. ``"red box"``.
    """

    subject: str
    relation: str
    object: str

    def __post_init__(self) -> None:
        for name in ("subject", "relation", "object"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise TypeError(f"Goal.{name} must be a str, not {type(value).__name__} ({value!r}); e.g. "
                                "Goal(subject='duck', relation='in', object='red box')")
        if self.relation not in RELATIONS:
            raise ValueError(
                f"unsupported relation {self.relation!r}; supported relations are {', '.join(RELATIONS)}"
            )
        if not self.subject.strip() or not self.object.strip():
            raise ValueError(f"a goal needs a non-empty subject and object, got {self!r}")

    def sentence(self) -> str:
        """A plain canonical sentence for this goal, e.g. ``"the duck is in the red box"``."""
        return f"the {self.subject} is {self.relation} the {self.object}"
