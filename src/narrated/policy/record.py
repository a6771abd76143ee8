"""`narrated record`: policy rollouts of a narrated Gymnasium env, written as a Minari dataset.

Each episode is one instructed rollout: the env (``gym.make(--env-id)``: any registered ``narrated/``
env id; by default the policy's task's, ``narrated/PlaceObject-v0`` or ``narrated/PlaceRelation-v0``) is
reset with a test-episode seed (from ``TEST_SEED_START`` + ``--seed`` on, so rollouts never replay
training layouts) and stepped with the greedy actions of ``--policy`` (a `narrated train-policy`
checkpoint, `load_policy`) or, with ``--random``, with actions drawn from a seeded generator. Minari's
`DataCollector` records observations (object features or the RGB dict), actions, rewards and, per step,
the instruction ``sentence``, the episode seed, the step and whether the episode succeeded by the
ground-truth rule (`RecordStepData`). The env's spec is stored, so ``dataset.recover_environment()``
rebuilds the same env.

Minari keeps datasets under ``MINARI_DATASETS_PATH``: this command points it at a temporary folder
beside ``--out`` while it records and renames that folder onto ``--out`` at the end, so nothing is
written outside ``--out`` (Minari's own temporary files included) and a failed run leaves nothing there.
Load the result with ``MINARI_DATASETS_PATH=OUT`` and ``minari.load_dataset(DATASET_ID)``.
"""

from __future__ import annotations

import os
import warnings
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import narrated.policy.envs  # noqa: F401  (registers the narrated/ env ids)
from narrated import __version__
from narrated.config.record import Config
from narrated.errors import ConfigError, NarratedError
from narrated.folders import check_out, staged_folder
from narrated.policy.checkpoint import load_policy
from narrated.policy.envs import PLACE_OBJECT_ID, PLACE_RELATION_ID
from narrated.policy.envs.place import ACTIONS
from narrated.seeds import TEST_SEED_START


class RecordError(NarratedError):
    """Rollouts cannot be recorded as asked; the message says what to change."""


def run(config: Config) -> None:
    """Record and print a summary with the snippet that loads the dataset."""
    summary = record(config)
    print(f"wrote {summary['out']}: Minari dataset {summary['dataset_id']!r}, {summary['episodes']} episodes, "
          f"{summary['steps']} steps of {summary['env_id']}, success {summary['success_rate']:.0%}; load it with "
          f"MINARI_DATASETS_PATH={summary['out']} python -c \"import minari; "
          f"print(minari.load_dataset('{summary['dataset_id']}'))\"")


def record(config: Config) -> dict[str, Any]:
    """Roll out and write the Minari dataset at `config.out`.

    Returns:
        ``out``, ``dataset_id``, ``env_id``, ``episodes``, ``steps``, ``success_rate``.

    Raises:
        ConfigError: neither or both of --policy and --random; an unknown env id.
        RecordError: `out` holds files; the policy does not fit the env; minari is not installed.
    """
    config.validate()
    minari = _import_minari()
    out = Path(config.out)
    check_out(out, config.overwrite, RecordError)
    actor, obs_mode, env_id = _actor(config)
    config = replace(config, env_id=env_id)
    dataset_id = config.dataset_id or default_dataset_id(env_id, config.random)
    with staged_folder(out, config.overwrite, "record", RecordError) as staging, _datasets_path(staging):
        summary = _collect(minari, config, actor, obs_mode, dataset_id)
    return {**summary, "out": out, "dataset_id": dataset_id, "env_id": config.env_id}


def default_dataset_id(env_id: str, random: bool) -> str:
    """``narrated/<env name>-<policy|random>-v0``: e.g. ``narrated/placeobject-policy-v0``."""
    name = env_id.split("/")[-1].rsplit("-v", 1)[0].lower()
    return f"narrated/{name}-{'random' if random else 'policy'}-v0"


def _collect(minari, config: Config, actor, obs_mode: str, dataset_id: str) -> dict[str, Any]:
    env = _make_env(config, obs_mode)
    collector = minari.DataCollector(env, step_data_callback=RecordStepData, record_infos=True,
                                     data_format="arrow", jpeg_encoding=False)
    steps = successes = 0
    try:
        for k in range(config.episodes):
            observation, _ = collector.reset(seed=TEST_SEED_START + config.seed + k)
            done = False
            while not done:
                observation, _, terminated, truncated, info = collector.step(actor(observation))
                steps += 1
                done = terminated or truncated
            successes += bool(info.get("is_success", False))
        with warnings.catch_warnings():  # Minari asks for a code permalink and an author e-mail
            warnings.filterwarnings("ignore", message="`(code_permalink|author_email)` is set to None")
            _create(collector, config, env, obs_mode, dataset_id)
    finally:
        collector.close()
    return {"episodes": config.episodes, "steps": steps, "success_rate": successes / max(1, config.episodes)}


def _create(collector, config: Config, env, obs_mode: str, dataset_id: str) -> None:
    collector.create_dataset(
        dataset_id=dataset_id,
        eval_env=env.spec,
        algorithm_name="random actions" if config.random else f"narrated DQN policy {Path(config.policy).name}",
        author="narrated",
        description=(f"{config.episodes} rollouts of {config.env_id} ({obs_mode} observations, {config.split} "
                     f"objects, {config.reward} reward) recorded by `narrated record`; per-step infos carry "
                     "the instruction sentence, the episode seed and the ground-truth success."),
        requirements=[f"narrated=={__version__}", f"gymnasium=={gym.__version__}"],
    )


class RecordStepData:
    """Minari step callback: infos of one fixed shape (Minari needs every step's info alike).

    The env's info gains ``is_success`` only on the last step; here every step has ``sentence``,
    ``episode_seed``, ``step`` and ``is_success`` (False until the last step says otherwise).
    """

    def __init__(self) -> None:
        from minari import StepDataCallback  # minari is optional: imported when recording starts

        self._base = StepDataCallback()

    def __call__(self, env, obs, info, action=None, rew=None, terminated=None, truncated=None):
        step = self._base(env=env, obs=obs, info=info, action=action, rew=rew, terminated=terminated,
                          truncated=truncated)
        step["info"] = {"sentence": str(info.get("sentence", "")), "episode_seed": int(info.get("episode_seed", -1)),
                        "step": int(info.get("step", 0)), "is_success": bool(info.get("is_success", False))}
        return step


def _make_env(config: Config, obs_mode: str):
    if config.env_id not in gym.registry:
        known = ", ".join(sorted(k for k in gym.registry if k.startswith("narrated/")))
        raise ConfigError(f"--env-id {config.env_id!r} is not a registered env; the narrated ones are {known}")
    extra = {}
    if not config.random and config.policy is not None and config.env_id != "narrated/PlaceObject-v0":
        encoding = load_policy(config.policy).goal_encoding  # an embedding policy needs embedded instructions
        extra = {"goal_encoding": encoding} if encoding != "onehot" else {}
    return gym.make(config.env_id, obs_mode=obs_mode, split=config.split, reward=config.reward, **extra)


def _actor(config: Config):
    """(the function from observation to action, the observation mode, the env id)."""
    if config.random:
        rng = np.random.default_rng(config.seed)
        return (lambda observation: int(rng.integers(len(ACTIONS)))), config.obs or "object", \
            config.env_id or PLACE_OBJECT_ID

    policy = load_policy(config.policy)
    if config.obs is not None and config.obs != policy.obs_mode:
        raise RecordError(f"--policy {config.policy} takes {policy.obs_mode} observations, not --obs {config.obs}; "
                          "drop --obs or pass a policy trained on it")
    env_id = config.env_id or (PLACE_OBJECT_ID if getattr(policy, "task", "in") == "in" else PLACE_RELATION_ID)
    return _checked(policy, config), policy.obs_mode, env_id


def _checked(policy, config: Config):
    """`policy.act`, with a one-line error if the env's observations do not fit the network."""

    def act(observation) -> int:
        try:
            return policy.act(observation)
        except RuntimeError as error:  # torch: shapes that do not multiply
            raise RecordError(f"--policy {config.policy} does not fit the observations of {config.env_id} "
                              f"({error}); pass the --env-id it was trained on") from error

    return act


@contextmanager
def _datasets_path(path: Path):
    """Point MINARI_DATASETS_PATH at `path` within the block (Minari reads it when it writes)."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())  # Minari joins a relative one twice
    try:
        yield
    finally:
        if before is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def _import_minari():
    try:
        import minari
    except ImportError as error:
        raise RecordError("recording needs minari with its DataCollector: pip install 'narrated[export]'") from error
    return minari
