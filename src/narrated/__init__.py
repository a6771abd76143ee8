"""narrated: reward learning from narrated demonstrations (Tung et al., CVPR 2018)."""

from __future__ import annotations

from narrated.goals import RELATIONS, Goal

__version__ = "0.1.0"
__all__ = ["RELATIONS", "Goal", "RewardDetector", "__version__"]


def __getattr__(name: str):
    # RewardDetector pulls in torch; import it only when asked for.
    if name == "RewardDetector":
        from narrated.reward.detector import RewardDetector

        return RewardDetector
    raise AttributeError(f"module 'narrated' has no attribute {name!r}")
