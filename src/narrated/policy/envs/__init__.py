"""Gymnasium environments of the policy stage, registered under the ``narrated/`` namespace.

``narrated/PlaceObject-v0``: put the held subject inside a container (the paper's task).
``narrated/PlaceRelation-v0``: any of the six relations, told in the observation (see `narrated.policy.envs.place`).
"""

from gymnasium.envs.registration import register, registry

from narrated.goals import RELATIONS

PLACE_OBJECT_ID = "narrated/PlaceObject-v0"
PLACE_RELATION_ID = "narrated/PlaceRelation-v0"

if PLACE_OBJECT_ID not in registry:
    register(id=PLACE_OBJECT_ID, entry_point="narrated.policy.envs.place:PlaceObjectEnv")
if PLACE_RELATION_ID not in registry:
    register(id=PLACE_RELATION_ID, entry_point="narrated.policy.envs.place:PlaceObjectEnv",
             kwargs={"relations": RELATIONS})

__all__ = ["PLACE_OBJECT_ID", "PLACE_RELATION_ID"]
