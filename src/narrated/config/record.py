"""The config of `narrated record` (`narrated.policy.record`)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from narrated.config.choices import ObsMode, RewardKind, Split
from narrated.errors import ConfigError

#: A Minari dataset id: ``[namespace/]name-vN``, each part a plain name.
_DATASET_ID = re.compile(r"^([A-Za-z0-9_][A-Za-z0-9_.-]*/)?[A-Za-z0-9_][A-Za-z0-9_.-]*-v\d+$")


@dataclass(frozen=True)
class Config:
    """Record policy rollouts of a narrated env as a Minari dataset (minari.load_dataset opens it)."""

    out: Path
    """The Minari datasets folder to write (MINARI_DATASETS_PATH for loading); must not exist or be empty."""
    episodes: int = 10
    """How many rollouts to record."""
    policy: str | Path | None = None
    """A policy checkpoint folder (`narrated train-policy`) or its store URL; give this or --random."""
    random: bool = False
    """Take seeded uniformly random actions instead of a policy's."""
    env_id: str | None = None
    """The Gymnasium env id (any registered narrated/ env); None: the policy's task's env
    (narrated/PlaceRelation-v0 for a --task relations policy), narrated/PlaceObject-v0 with --random."""
    obs: ObsMode | None = None
    """Observation mode; None: the policy's (object with --random)."""
    split: Split = "seen"
    """Which objects the episodes use."""
    reward: RewardKind = "oracle"
    """The env's reward: R_gt (oracle) or the reward detector (learned)."""
    seed: int = 0
    """Episode k is reset with seed TEST_SEED_START + seed + k (and random actions use this seed)."""
    dataset_id: str | None = None
    """Minari dataset id, namespace/name-vN; None: narrated/<env name>-<policy|random>-v0."""
    overwrite: bool = False
    """Replace --out if it already holds files (only once the new dataset is complete)."""

    def validate(self) -> None:
        """Cross-field checks (the CLI calls this before work starts)."""
        if (self.policy is None) == (not self.random):
            raise ConfigError("give either --policy PATH or --random (exactly one of them)")
        if self.env_id is not None and not self.env_id.startswith("narrated/"):
            raise ConfigError(f"--env-id {self.env_id!r} is not a narrated env; record rolls out the narrated/ envs "
                              "(narrated/PlaceObject-v0, narrated/PlaceRelation-v0)")
        if self.dataset_id is not None and (not _DATASET_ID.match(self.dataset_id) or ".." in self.dataset_id):
            raise ConfigError(f"--dataset-id {self.dataset_id!r} is not a Minari dataset id; write it as "
                              "namespace/name-vN (letters, digits, '_', '.', '-'), e.g. narrated/place-random-v0")
