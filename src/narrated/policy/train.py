"""``narrated train-policy``: DQN (Stable-Baselines3) on ``narrated/PlaceObject-v0`` with the paper's settings.

Reads top to bottom: config, env and model setup (or resume), the learning loop with its callbacks
(learning-curve evaluations, resumable checkpoints, progress bar), saving.
"""

from __future__ import annotations

import os
import pickle
import shutil
import tempfile
import time
import zipfile
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from narrated.config.train_policy import Config
from narrated.errors import masked_record
from narrated.folders import created_mode
from narrated.policy.checkpoint import PolicyCheckpointError, load_policy, save_policy
from narrated.policy.envs.place import EPISODE_STEPS, PlaceObjectEnv
from narrated.policy.evaluate import evaluate, evaluate_relations, sb3_actor
from narrated.policy.nets import PaperDQN, RandomShiftReplayBuffer, policy_kwargs, policy_name
from narrated.policy.resume import check_resumable
from narrated.progressbar import PlainProgress, interactive
from narrated.seeds import train_env_seed
from narrated.staging import staged
from narrated.storage import is_remote, local_folder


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
        # Runs in a SubprocVecEnv worker, which unpickles this closure by value: the env ids must be
        # registered there, so the registering import stays here.
        import gymnasium as gym

        import narrated.policy.envs  # noqa: F401  (registers the ids)

        env = gym.make("narrated/PlaceObject-v0", obs_mode=config.obs, split=split, reward=config.reward,
                       shaped=config.shaped, synthesis_samples=config.synthesis_samples,
                       shaping_scale=config.shaping_scale, progress_scale=config.progress_scale,
                       **config.env_kwargs())
        env.reset(seed=train_env_seed(config.seed, rank))
        return Monitor(env, info_keywords=("is_success",))

    return make


def train(config: Config, scorer=None, callbacks: list | None = None) -> TrainResult:
    """Train (or resume) a policy; see `Config`. `scorer` overrides the reward detector (tests); `callbacks`
    are further SB3 callbacks (e.g. Table 2b's per-relation learning curves)."""
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
    set_random_seed(config.seed)
    start = time.time()
    out = Path(config.output) / config.run_name()
    check_resumable(config, out, resumes=resume_folder(out) is not None)  # before any env or network is built
    factories = [make_env_fn(config, rank=i) for i in range(config.n_envs)]
    if scorer is not None:
        factories = [_with_scorer(config, scorer)]
    env = SubprocVecEnv(factories) if config.n_envs > 1 and scorer is None else DummyVecEnv(factories)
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
            tau=config.tau, max_grad_norm=config.max_grad_norm, device=config.device,
        )
    callback_list, curve = _callbacks(config, out, scorer)
    for extra in callbacks or []:
        callback_list.callbacks.append(extra)
    remaining = max(0, config.timesteps - model.num_timesteps)
    lines = config.progress and not interactive()  # SB3's bar redraws in place: a log gets plain lines instead
    if lines:
        callback_list.callbacks.append(ProgressLines(config.timesteps))
    model.learn(remaining, callback=callback_list, reset_num_timesteps=False, tb_log_name="dqn",
                progress_bar=config.progress and not lines)
    save_policy(model, out, config.obs, _jsonable(config), task=config.task, goal_encoding=config.goal_encoding,
                goal_features=int(env.get_attr("goal_features")[0]))
    env.close()
    return TrainResult(out, curve, time.time() - start)


def _with_scorer(config: Config, scorer):
    def make():
        env = PlaceObjectEnv(obs_mode=config.obs, reward=config.reward, shaped=config.shaped, scorer=scorer,
                             synthesis_samples=config.synthesis_samples, shaping_scale=config.shaping_scale,
                             progress_scale=config.progress_scale, **config.env_kwargs())
        env.reset(seed=train_env_seed(config.seed))
        return Monitor(env, info_keywords=("is_success",))

    return make


def _callbacks(config: Config, out: Path, scorer):
    curve: list[tuple[int, float]] = []

    class LearningCurve(BaseCallback):
        """Test success vs training episodes, every `eval_every` action selections; logged to TensorBoard."""

        def _on_training_start(self) -> None:
            self.env = PlaceObjectEnv(obs_mode=config.obs, split="seen", **config.env_kwargs())  # the rule only
            self.logger.record("hparams/config", str(masked_record(_jsonable(config))))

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


class ProgressLines(BaseCallback):
    """Training progress for a log (`narrated.progressbar.PlainProgress`): action selections done of `total`,
    a line at the start, every 30 s and at the end."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total

    def _on_training_start(self) -> None:
        self.lines = PlainProgress(total=self.total, initial=self.model.num_timesteps, desc="action selections")

    def _on_step(self) -> bool:
        self.lines.set(self.num_timesteps)
        return True

    def _on_training_end(self) -> None:
        self.lines.close()


def save_resume(model, out: Path) -> Path:
    """Write SB3's model and replay buffer as ``out/resume``, swapped in whole (SB3 writes in place): a kill
    at any moment leaves the previous checkpoint or the new one, never a half-written file."""
    out.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=".resume.partial-", dir=out))
    os.chmod(partial, created_mode(folder=True))  # it becomes out/resume: the umask's mode, not mkdtemp's 0700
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
    for stale in Path(out).glob(".resume.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    for folder in (Path(out) / "resume", Path(out) / ".resume.old"):
        if (folder / "model.zip").is_file():
            return folder
    return None


def load_resume(folder: Path, env, tensorboard_log: str):
    """The SB3 model (and replay buffer) saved by `save_resume`; a corrupt one is refused with what to do."""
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
    """The `narrated train-policy` command; a store URL as --output: this run's folder is written locally
    (resuming from what the store holds) and uploaded when it is done (`narrated.staging.staged`)."""
    if not is_remote(config.output):
        return _run(replace(config, output=local_folder(config.output)))
    with staged(f"{str(config.output).rstrip('/')}/{config.run_name()}", what="--output") as out:
        _run(replace(config, output=out.parent, name=config.run_name()))


def _run(config: Config) -> None:
    result = train(config)
    print(f"saved {result.policy_dir} after {result.wall_s:.0f} s")
    policy = load_policy(result.policy_dir)
    if config.task == "relations":
        measured = evaluate_relations(policy.act, config.obs, 30, goal_encoding=policy.goal_encoding)
        for (relation, split), success in measured.items():
            print(f"test success ({relation}, {split}, 30 episodes): {success:.2f}")
        return
    for split in ("seen", "unseen"):
        env = PlaceObjectEnv(obs_mode=config.obs, split=split)
        print(f"test success ({split}, 50 episodes): {evaluate(policy.act, env, 50):.2f}")
        env.close()
