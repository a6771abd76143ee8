"""``narrated train-policy``: DQN (Stable-Baselines3) on ``narrated/PlaceObject-v0`` with the paper's settings.

Reads top to bottom: config, env and model setup (or resume), the learning loop with its callbacks
(learning-curve evaluations, resumable checkpoints, progress bar), saving.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

from narrated.errors import ConfigError, check_fields, validate_on_init


@dataclass(frozen=True)
class Config:
    """Train an instructable pick-and-place policy with DQN."""

    task: Literal["in", "relations"] = "in"
    """The task: "in" (narrated/PlaceObject-v0, the paper's) or "relations" (narrated/PlaceRelation-v0: all six
    relations, the relation told in the observation; one policy for all)."""
    relation_weights: tuple[float, ...] | None = None
    """--task relations: sampling weights of in, on, behind, in front of, left of, right of (None: uniform)."""
    goal_encoding: Literal["onehot", "embedding"] = "onehot"
    """--task relations: tell the policy the relation as a one-hot (from the parser) or as the reward detector's
    relation embedding of the instruction (training instructions narrated by the teacher's templates)."""
    obs: Literal["object", "rgb"] = "object"
    """Observation: the object-factorized state (ObjectPolicyNet) or the 72x72 image (RGBPolicyNet)."""
    reward: Literal["oracle", "learned"] = "oracle"
    """R_gt (ground-truth rule + true-centre shaping) or R_d (reward detector + analysis-by-synthesis shaping)."""
    shaped: bool = True
    """Add distance shaping to the binary reward (--no-shaped: the binary-only ablation)."""
    timesteps: int = 10_000
    """Action selections to train for (5 per episode)."""
    seed: int = 0
    """Seed of the network, exploration and training episodes."""
    learning_rate: float = 1e-3
    """Adam learning rate (paper: 0.001)."""
    batch_size: int = 512
    """Minibatch size (paper: 512)."""
    train_freq: int = 5
    """Action selections per gradient step (paper: 5)."""
    gradient_steps: int = 1
    """Gradient steps per `train_freq` action selections (paper: 1)."""
    buffer_size: int | None = None
    """Replay buffer capacity in transitions; None: 100k (object) or 50k (rgb, ~1.6 GB of images)."""
    learning_starts: int = 1000
    """Action selections before the first gradient step."""
    gamma: float = 0.99
    """Discount factor."""
    augment_shift: int = 0
    """RGB only: shift replayed images by up to this many pixels (DrQ-style augmentation; 0: off, the paper)."""
    target_update_interval: int = 50
    """Action selections between target-network updates (not fixed by the paper; 50 = every 10 gradient steps:
    with 500, a 4000-selection run updated its target 6 times and reached 0.45 seen vs 0.58)."""
    exploration_initial: float = 0.8
    """Initial exploration rate (paper: 0.8)."""
    exploration_decay: float = 0.1
    """Exploration decrement per stair (paper: 0.1)."""
    exploration_every: int = 1000
    """Action selections per stair (paper: 1000)."""
    exploration_final: float = 0.0
    """Floor of the exploration rate."""
    n_envs: int = 1
    """Environments; > 1 runs them in subprocesses (SubprocVecEnv)."""
    eval_every: int = 0
    """Evaluate on test episodes every this many action selections for the learning curve (0: never)."""
    eval_episodes: int = 50
    """Test episodes per learning-curve point."""
    shaping_scale: float | None = None
    """Shaping return per metre gained towards the goal; None: the reward provider's (R_gt 20, R_d 5)."""
    synthesis_samples: int = 32
    """Placements analysis-by-synthesis samples per episode (learned reward)."""
    checkpoint_every: int = 5000
    """Action selections between resumable checkpoints (0: none)."""
    output: Path = Path("checkpoints/policy")
    """Folder of saved policies; this run goes to output/name."""
    name: str | None = None
    """Run name; default obs-reward[-binary]-seedN."""
    runs_dir: Path = Path("runs")
    """TensorBoard log root."""
    progress: bool = True
    """Show a progress bar."""
    extra: dict = field(default_factory=dict)
    """Further keyword arguments for `PaperDQN` (advanced)."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        from narrated.policy.envs.tasks import weights_problem

        if self.task == "in" and (self.relation_weights is not None or self.goal_encoding != "onehot"):
            raise ConfigError("--relation-weights and --goal-encoding apply to --task relations only")
        problem = weights_problem(self.relation_weights)
        if problem:
            raise ConfigError(f"--relation-weights: {problem} (in, on, behind, in front of, left of, right of)")
        if self.augment_shift and self.obs != "rgb":
            raise ConfigError("--augment-shift shifts images; it needs --obs rgb (obs='rgb')")
        if self.buffer_size is not None and self.buffer_size < self.batch_size:
            raise ConfigError(f"--buffer-size ({self.buffer_size}) must hold at least one batch "
                              f"(--batch-size {self.batch_size})")

    def run_name(self) -> str:
        task = "" if self.task == "in" else ("relations-" if self.goal_encoding == "onehot" else "relations-emb-")
        return self.name or f"{task}{self.obs}-{self.reward}{'' if self.shaped else '-binary'}-seed{self.seed}"

    def env_kwargs(self) -> dict:
        """The `PlaceObjectEnv` keyword arguments of this run's task (no reward, split or observation)."""
        if self.task == "in":
            return {}
        from narrated.goals import RELATIONS

        return {"relations": RELATIONS, "relation_weights": self.relation_weights, "goal_encoding": self.goal_encoding}


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes:
        policy_dir: the saved policy (model.safetensors + config.json).
        curve: (training episodes, test success) learning-curve points.
        wall_s: training wall time (s).
    """

    policy_dir: Path
    curve: list[tuple[int, float]]
    wall_s: float


def make_env_fn(config: Config, split: str = "seen", rank: int = 0):
    """A picklable env factory for vectorised training."""

    def make():
        import gymnasium as gym
        from stable_baselines3.common.monitor import Monitor

        import narrated.policy.envs  # noqa: F401  (registers the ids)

        env = gym.make("narrated/PlaceObject-v0", obs_mode=config.obs, split=split, reward=config.reward,
                       shaped=config.shaped, synthesis_samples=config.synthesis_samples,
                       shaping_scale=config.shaping_scale, **config.env_kwargs())
        env.reset(seed=config.seed * 1000 + rank)
        return Monitor(env, info_keywords=("is_success",))

    return make


def train(config: Config, scorer=None, callbacks: list | None = None) -> TrainResult:
    """Train (or resume) a policy; see `Config`. `scorer` overrides the reward detector (tests); `callbacks`
    are further SB3 callbacks (e.g. Table 2b's per-relation learning curves)."""
    import time

    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from narrated.policy.checkpoint import save_policy
    from narrated.policy.nets import PaperDQN, RandomShiftReplayBuffer, policy_kwargs, policy_name

    torch.set_num_threads(1)
    set_random_seed(config.seed)
    start = time.time()
    factories = [make_env_fn(config, rank=i) for i in range(config.n_envs)]
    if scorer is not None:
        factories = [_with_scorer(config, scorer)]
    env = SubprocVecEnv(factories) if config.n_envs > 1 and scorer is None else DummyVecEnv(factories)
    out = Path(config.output) / config.run_name()
    resume = resume_folder(out)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    log_dir = Path(config.runs_dir) / f"train-policy__{config.run_name()}__{config.seed}__{stamp}"
    if resume is not None:
        model = load_resume(resume, env, str(log_dir))
        print(f"resuming {config.run_name()} from {model.num_timesteps} action selections")
    else:
        buffer = config.buffer_size or (50_000 if config.obs == "rgb" else 100_000)
        augment = {}
        if config.augment_shift:
            if config.obs != "rgb":
                raise ValueError("augment_shift shifts images; it needs obs='rgb'")
            augment = {"replay_buffer_class": RandomShiftReplayBuffer,
                       "replay_buffer_kwargs": {"pad": config.augment_shift}}
        model = PaperDQN(
            policy_name(config.obs), env, learning_rate=config.learning_rate, buffer_size=buffer,
            learning_starts=config.learning_starts, batch_size=config.batch_size, gamma=config.gamma,
            **augment,
            train_freq=config.train_freq, gradient_steps=config.gradient_steps,
            target_update_interval=config.target_update_interval,
            exploration_initial=config.exploration_initial, exploration_decay=config.exploration_decay,
            exploration_every=config.exploration_every, exploration_final=config.exploration_final,
            policy_kwargs=policy_kwargs(config.obs), tensorboard_log=str(log_dir), seed=config.seed,
            device="cpu", **config.extra,
        )
    callback_list, curve = _callbacks(config, out, scorer)
    for extra in callbacks or []:
        callback_list.callbacks.append(extra)
    remaining = max(0, config.timesteps - model.num_timesteps)
    model.learn(remaining, callback=callback_list, reset_num_timesteps=False, tb_log_name="dqn",
                progress_bar=config.progress)
    save_policy(model, out, config.obs, _jsonable(config), task=config.task, goal_encoding=config.goal_encoding,
                goal_features=int(env.get_attr("goal_features")[0]))
    env.close()
    return TrainResult(out, curve, time.time() - start)


def _with_scorer(config: Config, scorer):
    def make():
        from stable_baselines3.common.monitor import Monitor

        from narrated.policy.envs.place import PlaceObjectEnv

        env = PlaceObjectEnv(obs_mode=config.obs, reward=config.reward, shaped=config.shaped, scorer=scorer,
                             synthesis_samples=config.synthesis_samples, shaping_scale=config.shaping_scale,
                             **config.env_kwargs())
        env.reset(seed=config.seed * 1000)
        return Monitor(env, info_keywords=("is_success",))

    return make


def _callbacks(config: Config, out: Path, scorer):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from narrated.policy.envs.place import EPISODE_STEPS, PlaceObjectEnv
    from narrated.policy.evaluate import evaluate, sb3_actor

    curve: list[tuple[int, float]] = []

    class LearningCurve(BaseCallback):
        """Test success vs training episodes, every `eval_every` action selections; logged to TensorBoard."""

        def _on_training_start(self) -> None:
            self.env = PlaceObjectEnv(obs_mode=config.obs, split="seen", **config.env_kwargs())  # the rule only
            self.logger.record("hparams/config", str(_jsonable(config)))

        def _on_step(self) -> bool:
            if config.eval_every and self.num_timesteps % config.eval_every < self.training_env.num_envs:
                success = evaluate(sb3_actor(self.model), self.env, config.eval_episodes)
                curve.append((self.num_timesteps // EPISODE_STEPS, success))
                self.logger.record("eval/test_success_seen", success)
            return True

        def _on_training_end(self) -> None:
            self.env.close()

    class Resumable(BaseCallback):
        """SB3 model + replay buffer under out/resume every `checkpoint_every` action selections."""

        def _on_step(self) -> bool:
            if config.checkpoint_every and self.num_timesteps % config.checkpoint_every < self.training_env.num_envs:
                save_resume(self.model, out)
            return True

    return CallbackList([LearningCurve(), Resumable()]), curve


def save_resume(model, out: Path) -> Path:
    """Write SB3's model and replay buffer as ``out/resume``, swapped in whole (SB3 writes in place): a kill
    at any moment leaves the previous checkpoint or the new one, never a half-written file."""
    import shutil
    import tempfile

    out.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=".resume.partial-", dir=out))
    model.save(partial / "model.zip")
    model.save_replay_buffer(partial / "replay_buffer.pkl")
    final, old = out / "resume", out / ".resume.old"
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        final.rename(old)
    partial.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def resume_folder(out: Path) -> Path | None:
    """The newest complete resume checkpoint: ``out/resume``, or ``out/.resume.old`` if a kill came between
    `save_resume`'s two renames; None if there is none. Stale partial folders are removed."""
    import shutil

    for stale in Path(out).glob(".resume.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    for folder in (Path(out) / "resume", Path(out) / ".resume.old"):
        if (folder / "model.zip").is_file():
            return folder
    return None


def load_resume(folder: Path, env, tensorboard_log: str):
    """The SB3 model (and replay buffer) saved by `save_resume`; a corrupt one is refused with what to do."""
    import pickle
    import zipfile

    from narrated.policy.checkpoint import PolicyCheckpointError
    from narrated.policy.nets import PaperDQN

    try:
        model = PaperDQN.load(folder / "model.zip", env=env, tensorboard_log=tensorboard_log)
        if (folder / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(folder / "replay_buffer.pkl")
    except (zipfile.BadZipFile, EOFError, pickle.UnpicklingError, KeyError, ValueError, OSError) as error:
        raise PolicyCheckpointError(f"{folder}: the resume checkpoint cannot be read ({type(error).__name__}: "
                                    f"{error}); delete {folder} to train from the start") from error
    return model


def _jsonable(config: Config) -> dict:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}


def run(config: Config) -> None:
    """The `narrated train-policy` command."""
    from narrated.policy.envs.place import PlaceObjectEnv
    from narrated.policy.evaluate import evaluate

    result = train(config)
    print(f"saved {result.policy_dir} after {result.wall_s:.0f} s")
    from narrated.policy.checkpoint import load_policy

    policy = load_policy(result.policy_dir)
    if config.task == "relations":
        from narrated.policy.table2b import evaluate_relations

        measured = evaluate_relations(policy.act, config.obs, 30, goal_encoding=policy.goal_encoding)
        for (relation, split), success in measured.items():
            print(f"test success ({relation}, {split}, 30 episodes): {success:.2f}")
        return
    for split in ("seen", "unseen"):
        env = PlaceObjectEnv(obs_mode=config.obs, split=split)
        print(f"test success ({split}, 50 episodes): {evaluate(policy.act, env, 50):.2f}")
        env.close()
