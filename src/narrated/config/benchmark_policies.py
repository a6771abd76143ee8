"""The config of `narrated benchmark policies` (`narrated.policy.benchmark`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.config.choices import ObsMode, RewardKind, Task
from narrated.config.train_policy import check_run_seeds
from narrated.errors import ConfigError, check_fields, holds_policy_checkpoint, input_path, validate_on_init
from narrated.executors import ExecutorKind, check_executor

#: Relation sampling weights of Table 2b's six-relation runs and the shipped policy (in, on, behind, in front of,
#: left of, right of): the two precise tasks twice as often as each directional one (docs/policy.md says why).
RELATION_WEIGHTS = (2.0, 2.0, 1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Config:
    """Reproduce Table 2: success of trained policies on seen and unseen objects."""

    task: Task = "in"
    """"in": the paper's Table 2; "relations": Table 2b, one ObjectPolicyNet for all six relations per seed and
    reward, success per relation, beside the "in" specialist (see `narrated.policy.table2b`)."""
    relations_timesteps: int = 30_000
    """--task relations: action selections per six-relation run (the specialist gets --timesteps)."""
    specialist: bool = True
    """--task relations: also train the "in" specialist (PlaceObject-v0) for the comparison."""
    relation_weights: tuple[float, ...] | None = RELATION_WEIGHTS
    """--task relations: sampling weights of in, on, behind, in front of, left of, right of (Table 2b's: in and on
    twice as often; pass 1 1 1 1 1 1 for uniform)."""
    detector: str | Path | None = None
    """The reward detector folder of R_d, or its store URL (s3://...) (None: the one shipped in the package)."""
    obs: tuple[ObsMode, ...] = ("object", "rgb")
    """Networks to train: object (ObjectPolicyNet) and/or rgb (RGBPolicyNet)."""
    rewards: tuple[RewardKind, ...] = ("oracle", "learned")
    """Rewards: oracle (R_gt), learned (R_d) and/or learned-dense (R_d+progress: a detector with a progress head)."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Training seeds (mean +- spread over them)."""
    timesteps: int = 8000
    """Action selections per ObjectPolicyNet run."""
    rgb_timesteps: int = 8000
    """Action selections per RGBPolicyNet run."""
    test_episodes: int = 200
    """Test episodes per split and policy."""
    curve_every: int = 2000
    """Action selections between learning-curve points (0: no curves)."""
    curve_episodes: int = 50
    """Test episodes per learning-curve point."""
    ablation: bool = False
    """Also train ObjectPolicyNet with binary-only R_gt (the shaping ablation)."""
    output: Path = Path("benchmarks/results/policy")
    """Folder for table.csv, learning_curves.png and the trained policies."""
    gradient_steps: int = 1
    """Gradient steps per 5 action selections, ObjectPolicyNet runs (paper: 1; an override when > 1)."""
    rgb_gradient_steps: int = 1
    """Gradient steps per 5 action selections, RGBPolicyNet runs (paper: 1)."""
    rgb_batch_size: int = 512
    """Minibatch of RGBPolicyNet runs (paper: 512; a CPU override when smaller: a 512-image step takes ~2 s)."""
    rgb_augment_shift: int = 0
    """RGBPolicyNet runs: shift replayed images by up to this many pixels (DrQ-style; 0: off, the paper)."""
    ablation_seeds: int = 0
    """Seeds of the ablation (0: all of `seeds`)."""
    workers: int = 1
    """Runs trained at once, each in its own process (one torch thread each)."""
    executor: ExecutorKind = "local"
    """Where the runs train: "local" (a fresh process per run) or "ray" (one Ray task per run, 1 CPU; on a
    multi-node cluster --output must be on a file system every node sees)."""
    ray_address: str | None = None
    """With --executor ray: "auto", "ray://host:10001", or None for a local Ray."""
    gpus_per_run: float = 0.0
    """With --executor ray: GPUs Ray gives each run (1: one each; 0.5: two runs share one; 0: CPU only); a run
    given a GPU trains its DQN on CUDA."""
    shaping_scale: float | None = None
    """Shaping return per metre gained towards the goal; None: the reward provider's (R_gt 20, R_d 5)."""
    progress_scale: float | None = None
    """learned-dense runs: return per unit of the detector's progress gained (None: the provider's, 1)."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        check_executor(self.executor, self.ray_address, self.gpus_per_run)
        check_run_seeds("seeds", self.seeds)
        if self.detector is not None and "://" not in str(self.detector):
            input_path("detector", self.detector, "dir", "give a reward checkpoint folder (`narrated finetune`)")
            if holds_policy_checkpoint(self.detector):
                raise ConfigError(f"--detector {self.detector} is a policy checkpoint, not a reward checkpoint; "
                                  "give a folder written by `narrated pretrain` or `narrated finetune`")
