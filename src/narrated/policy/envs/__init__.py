"""Gymnasium environments of the policy stage, registered under the ``narrated/`` namespace.

``narrated/PlaceObject-v0``: put the held subject inside a container (see `narrated.policy.envs.place`).
"""

from gymnasium.envs.registration import register, registry

PLACE_OBJECT_ID = "narrated/PlaceObject-v0"

if PLACE_OBJECT_ID not in registry:
    register(id=PLACE_OBJECT_ID, entry_point="narrated.policy.envs.place:PlaceObjectEnv")

__all__ = ["PLACE_OBJECT_ID"]
