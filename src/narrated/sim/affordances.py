"""What the robot can do with each catalogue asset, decided by simulation: hold it, put it in or on another.

The task family of the pick-and-place envs (`narrated.policy.envs.tasks`) is every (subject, relation,
reference) triple of the catalogue that physics allows, by these tests:

hold (the subject)
    The asset is free to move (containers are fixed to the table: mass 0) and its narrowest horizontal
    side fits between the open fingertips with `GRIP_SLACK` to spare (`gripper_opening`, measured on the
    Kuka's gripper at its open pose; the payload, 7 kg, is far above any asset's mass).
``in`` (a container)
    The subject, held upright at yaw 0 with its centre `RELEASE_HEIGHT` above the table as the envs hold
    it, is dropped over the container's floor at each of `PROBE_YAWS` of the container and each of
    `PROBE_OFFSETS` (a 3 x 3 grid 1 cm apart: the envs' release points fall up to 0.94 cm from any
    point) and settles; the rule of `narrated.sim.relations` judges the rest, and the subject's lowest
    point must be `BELOW_RIM` under the rim (the rule alone also reads a book lying across a box's walls
    as in it). A reference that is not a container has no inside (the rule's "in" needs one).
``on`` (a support)
    The same drops over the middle of the reference's top; the reference stands as the envs stand it,
    at rest and static. A container is never a support: the rule reads a subject resting in or on it
    as "in" or as nothing.
``behind`` / ``in front of`` / ``left of`` / ``right of``
    Any two different assets: the subject is put down on the table beside the reference.

A triple is **possible** if at least one drop satisfies the relation, and **allowed** if at least
`MIN_KEPT` of them do: a subject kept only when released exactly over the middle (a ball on the
orange) is refused, since the envs' release points rarely hit it, while the oracle planner, which
tries several release points an episode, finds one in a wider kept region (a duck, which rocks off
the book from most drops, is kept by 11 of 36). The verdicts of the whole catalogue are in
`TABLE_PATH` (``affordances.json``, next to this module), written by ``python -m
narrated.sim.affordances`` and checked against a fresh run by ``tests/sim/test_affordances.py``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from functools import cache, lru_cache
from pathlib import Path

import numpy as np

from narrated.goals import DIRECTIONAL, RELATIONS
from narrated.sim.assets import AssetSpec, asset, catalogue

#: Height (m) of the held subject's centre above the table when it is released (the envs' hold height).
RELEASE_HEIGHT = 0.20
#: What the open fingertips must leave around the narrowest side of a held object (m).
GRIP_SLACK = 0.01
#: Yaws (rad) of the reference at which the drops are probed.
PROBE_YAWS = (0.0, math.pi / 6, math.pi / 4, math.pi / 3)
#: Release offsets (m, x and y) from the middle of the container's floor or the support's top.
PROBE_OFFSETS = tuple((dx, dy) for dx in (-0.01, 0.0, 0.01) for dy in (-0.01, 0.0, 0.01))
#: Fraction of the drops that must meet the relation for the triple to be allowed: more than the middle
#: drop of each yaw (4 of 36), which is all a rounded top keeps and a release point rarely hits.
MIN_KEPT = 1 / 6
#: How far (m) below a container's rim a subject's lowest point must come to rest to be inside it.
BELOW_RIM = 0.005
#: Physics steps a released subject gets to settle (as the envs' drop).
SETTLE_STEPS = 360
#: The verdicts of the whole catalogue (see the module docstring).
TABLE_PATH = Path(__file__).with_name("affordances.json")
TABLE_VERSION = 1


@dataclass(frozen=True)
class Verdict:
    """Whether one (subject, relation, reference) triple is possible and allowed, and why.

    Attributes:
        possible: physics can meet the relation at all (some drop met it).
        allowed: the task family has the triple (see the module docstring).
        kept: drops that met the relation ("in" / "on"; 0 for the others).
        drops: drops simulated ("in" / "on"; 0 for the others).
        reason: why not, in words a refusal can print ("" when allowed).
    """

    possible: bool
    allowed: bool
    kept: int = 0
    drops: int = 0
    reason: str = ""


def gripper_opening() -> float:
    """The gap (m) between the Kuka gripper's fingertips when open, measured on its links' bounding boxes."""
    from narrated.sim.scene import TabletopScene

    with TabletopScene(image_size=(8, 8)) as scene:
        scene.move_gripper(np.array([0.0, 0.0, RELEASE_HEIGHT]))
        scene.open_gripper(True)
        return scene.fingertip_gap()


def hold_verdict(spec: AssetSpec, opening: float) -> Verdict:
    """Whether the gripper can hold `spec` (see the module docstring)."""
    if spec.is_container or spec.mass <= 0:
        return Verdict(False, False, reason=f"the {spec.name} is fixed to the table (a container): the gripper "
                                            "cannot pick it up")
    narrowest = min(footprint(spec))
    if narrowest > opening - GRIP_SLACK:
        return Verdict(False, False, reason=f"the {spec.name}'s narrowest side ({narrowest * 100:.1f} cm) does not "
                                            f"fit in the open gripper ({opening * 100:.1f} cm)")
    return Verdict(True, True)


@cache
def _sizes() -> dict[str, tuple[float, float, float]]:
    from narrated.sim.scene import TabletopScene

    with TabletopScene(image_size=(8, 8), with_robot=False) as scene:
        return {spec.name: scene.objects[scene.add_object(spec.name, (0.0, 0.0))].size for spec in catalogue()}


def footprint(spec: AssetSpec) -> tuple[float, float]:
    """The asset's horizontal extents (m) as loaded upright at yaw 0."""
    size = _sizes()[spec.name]
    return float(size[0]), float(size[1])


def rule_verdict(subject: AssetSpec, relation: str, reference: AssetSpec) -> Verdict | None:
    """The verdict the relation rule gives without simulating, or None when drops must decide."""
    if subject.name == reference.name:
        return Verdict(False, False, reason=f"the subject and the reference are both the {subject.name}")
    if relation in DIRECTIONAL:
        return Verdict(True, True)
    if relation == "in" and not reference.is_container:
        return Verdict(False, False, reason=f"the {reference.name} is not a container: nothing goes in it")
    if relation == "on" and reference.is_container:
        return Verdict(False, False, reason=f"the {reference.name} is a container: a thing put on it is in it "
                                            f"(say 'in the {reference.name}')")
    return None


class DropProbe:
    """A scene without the arm holding every catalogue asset once, for the "in" / "on" drops."""

    def __init__(self) -> None:
        from narrated.sim.scene import TabletopScene

        self.scene = TabletopScene(image_size=(8, 8), with_robot=False)
        self.handles = {spec.name: self.scene.add_object(spec.name, (0.0, 0.0)) for spec in catalogue()}
        self._park()

    def _park(self) -> None:
        for index, handle in enumerate(self.handles.values()):
            self.scene.place(handle, (5.0 + index, 5.0, 0.5))
            self.scene.set_static(handle)

    def drop(self, subject: str, relation: str, reference: str, yaw: float, offset) -> bool:
        """Drop `subject` over `reference` (yaw `yaw`) at `offset` from its middle; whether `relation` holds."""
        scene = self.scene
        self._park()
        held, below = self.handles[subject], self.handles[reference]
        scene.place(below, (0.0, 0.0), yaw)
        low, high = scene.aabb(below)
        middle = scene.pose(below)[0][:2] if relation == "in" else (low[:2] + high[:2]) / 2
        scene.set_static(held, static=False)
        scene.place(held, (middle[0] + offset[0], middle[1] + offset[1], RELEASE_HEIGHT), 0.0)
        scene.settle(max_steps=SETTLE_STEPS)
        if relation not in scene.relations(held, below):
            return False
        if relation == "in":  # the rule also reads a subject lying across the rim as in; physics wants it inside
            state = scene.body_state(below)
            return bool(scene.aabb(held)[0][2] < state.base_position[2] + state.container[2] - BELOW_RIM)
        return True

    def verdict(self, subject: AssetSpec, relation: str, reference: AssetSpec) -> Verdict:
        """The drops' verdict on an "in" / "on" triple (see the module docstring)."""
        kept = sum(self.drop(subject.name, relation, reference.name, yaw, offset)
                   for yaw in PROBE_YAWS for offset in PROBE_OFFSETS)
        drops = len(PROBE_YAWS) * len(PROBE_OFFSETS)
        allowed = kept >= MIN_KEPT * drops
        reason = ""
        if not allowed:
            where = "inside" if relation == "in" else "on top"
            fails = "does not fit in" if relation == "in" else "does not stay on"
            reason = f"the {subject.name} {fails} the {reference.name} ({kept} of {drops} simulated drops came to " \
                     f"rest {where})"
        return Verdict(kept > 0, allowed, kept, drops, reason)

    def close(self) -> None:
        self.scene.close()


def compute_table() -> dict:
    """Every triple's verdict over the catalogue (the content of `TABLE_PATH`)."""
    opening = gripper_opening()
    specs = catalogue()
    holds = {spec.name: hold_verdict(spec, opening) for spec in specs}
    probe = DropProbe()
    triples = {}
    try:
        for subject in specs:
            for relation in RELATIONS:
                for reference in specs:
                    verdict = holds[subject.name] if not holds[subject.name].allowed else None
                    verdict = verdict or rule_verdict(subject, relation, reference)
                    verdict = verdict or probe.verdict(subject, relation, reference)
                    triples[key(subject.name, relation, reference.name)] = asdict(verdict)
    finally:
        probe.close()
    return {"format_version": TABLE_VERSION, "gripper_opening": round(opening, 4),
            "hold": {name: asdict(verdict) for name, verdict in holds.items()}, "triples": triples}


def key(subject: str, relation: str, reference: str) -> str:
    """The table's key of a triple."""
    return f"{subject}|{relation}|{reference}"


@lru_cache(maxsize=1)
def table() -> dict:
    """The stored verdicts (`TABLE_PATH`)."""
    data = json.loads(TABLE_PATH.read_text())
    if data.get("format_version") != TABLE_VERSION:
        raise RuntimeError(f"{TABLE_PATH} has format {data.get('format_version')}, this code reads {TABLE_VERSION}: "
                           "regenerate it with `python -m narrated.sim.affordances`")
    return data


def verdict(subject: str, relation: str, reference: str) -> Verdict:
    """The stored verdict of a triple (catalogue names or synonyms)."""
    return Verdict(**table()["triples"][key(asset(subject).name, relation, asset(reference).name)])


def holdable(name: str) -> Verdict:
    """The stored verdict on holding an asset."""
    return Verdict(**table()["hold"][asset(name).name])


def write_table(path: Path = TABLE_PATH) -> dict:
    """Compute the table and write it to `path` atomically."""
    data = compute_table()
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        json.dump(data, stream, indent=1, sort_keys=True)
        stream.write("\n")
    os.replace(temporary, path)
    return data


if __name__ == "__main__":
    written = write_table()
    counts = [(v["possible"], v["allowed"]) for v in written["triples"].values()]
    print(f"{TABLE_PATH}: {len(counts)} triples, {sum(p for p, _ in counts)} possible, "
          f"{sum(a for _, a in counts)} allowed")
