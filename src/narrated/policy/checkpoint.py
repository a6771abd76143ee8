"""Self-describing policy checkpoints: ``model.safetensors`` (the Q network) + ``config.json``.

Loading needs no unpickling: the Q network is rebuilt from the observation mode in ``config.json``
and its weights read from the safetensors file. (Resuming a killed training run uses SB3's own
``resume/`` files next to it, which also hold the optimiser and replay buffer.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from narrated.atomic import atomic_path
from narrated.config.choices import GoalEncoding, ObsMode, Task
from narrated.errors import NarratedError, masked_record, non_finite_tensor, size_problem

#: 2: the object observation grew from 16 to 20 features (table-plane offsets); version-1 object policies do not load.
#: 3: the container's offset is read from its footprint (`container_footprint_centre`), not a fixed plane.
#: 4: the RGB observation comes from `observation_camera`, anti-aliased; object observations are unchanged, so
#: format-3 object policies still load.
#: 5: ``task`` ("in" or "relations"), ``goal_encoding`` ("onehot" or "embedding") and ``goal_features`` recorded;
#: a "relations" policy sees its goal features. Format-4 (and object format-3) policies are "in" policies and load.
FORMAT_VERSION = 5
TASKS = ("in", "relations")
#: The oldest format each observation mode still reads.
OLDEST_READABLE = {"object": 3, "rgb": 4}


class PolicyCheckpointError(NarratedError, ValueError):
    """A policy folder is missing, of another format version, corrupt, or not a policy at all."""


@dataclass
class Policy:
    """A greedy Q-network policy.

    Attributes:
        q_net: the SB3 ``QNetwork`` (features extractor + Q head).
        obs_mode: "object" or "rgb".
        config: the training configuration it was saved with.
    """

    q_net: object
    obs_mode: ObsMode
    config: dict
    task: Task = "in"
    goal_encoding: GoalEncoding = "onehot"
    goal_features: int = 0

    @property
    def relations(self) -> tuple[str, ...]:
        """The relations this policy was trained to carry out."""
        from narrated.goals import RELATIONS

        return ("in",) if self.task == "in" else RELATIONS

    def env_kwargs(self) -> dict:
        """The `PlaceObjectEnv` keyword arguments that give this policy the observations it was trained on."""
        from narrated.goals import RELATIONS

        return {} if self.task == "in" else {"relations": RELATIONS, "goal_encoding": self.goal_encoding}

    def act(self, observation) -> int:
        """The greedy action for one observation."""
        return int(np.argmax(self.q_values(observation)))

    def q_values(self, observation) -> np.ndarray:
        """The Q network's value of each action for one observation."""
        import torch

        with torch.no_grad():
            if self.obs_mode == "rgb":
                tensor = {
                    "rgb": torch.as_tensor(np.asarray(observation["rgb"]), dtype=torch.float32)[None],  # scaled by SB3
                    "step": torch.as_tensor(np.asarray(observation["step"]), dtype=torch.float32)[None],
                }
                if "goal" in observation:
                    tensor["goal"] = torch.as_tensor(np.asarray(observation["goal"]), dtype=torch.float32)[None]
            else:
                tensor = torch.as_tensor(np.asarray(observation), dtype=torch.float32)[None]
            return self.q_net(tensor)[0].numpy()


def save_policy(model, directory: str | Path, obs_mode: ObsMode, config: dict, task: Task = "in",
                goal_encoding: GoalEncoding = "onehot", goal_features: int = 0) -> Path:
    """Write the model's Q network and its configuration to `directory`.

    `task` is "in" or "relations"; a "relations" policy also records how it is told the goal
    (`goal_encoding`) and the size of that part of its observation (`goal_features`).
    """
    from safetensors.torch import save_file

    from narrated import __version__
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.q_net.state_dict().items()}
    with atomic_path(directory / "model.safetensors") as tmp:
        save_file(state, str(tmp))
    meta = {"format_version": FORMAT_VERSION, "narrated_version": __version__, "obs_mode": obs_mode,
            "task": task, "goal_encoding": goal_encoding, "goal_features": goal_features, "config": config}
    with atomic_path(directory / "config.json") as tmp:  # written last: a folder with it is complete
        tmp.write_text(json.dumps(masked_record(meta), indent=2, default=str), encoding="utf-8")
    return directory


def load_policy(directory: str | Path) -> Policy:
    """Rebuild a saved policy (see `save_policy`).

    Raises:
        PolicyCheckpointError: not a policy folder, another format, an impossible task, weights missing,
            truncated, of another network, or NaN or infinite.
    """
    import gymnasium as gym
    from safetensors import SafetensorError
    from safetensors.torch import load_file
    from stable_baselines3.dqn.policies import QNetwork

    from narrated.goals import RELATIONS
    from narrated.policy.envs.place import ACTIONS, observation_space
    from narrated.policy.nets import policy_kwargs
    from narrated.staging import fetch

    directory = fetch(directory, what="policy")  # a store URL: its local copy
    meta = _read_meta(directory)
    obs_mode = meta.get("obs_mode")
    version = meta.get("format_version")
    oldest = OLDEST_READABLE.get(obs_mode, FORMAT_VERSION)
    if not isinstance(version, int) or not oldest <= version <= FORMAT_VERSION:
        raise PolicyCheckpointError(f"{directory} has checkpoint format {version}; this version reads "
                                    f"{obs_mode!r} policies of formats {oldest}-{FORMAT_VERSION}; retrain with "
                                    "`narrated train-policy`")
    task = meta.get("task", "in")
    if task not in TASKS:
        raise PolicyCheckpointError(f"{directory} is a policy of an unknown task {task!r} (known: "
                                    f"{', '.join(TASKS)}); retrain with `narrated train-policy`")
    goal_encoding = meta.get("goal_encoding", "onehot")
    if goal_encoding not in ("onehot", "embedding") or (task != "in" and version < 5):
        raise PolicyCheckpointError(f"{directory} describes an impossible policy (task {task!r}, goal encoding "
                                    f"{goal_encoding!r}, format {version}); retrain with `narrated train-policy`")
    goal_features = 0 if task == "in" else meta.get("goal_features", len(RELATIONS))
    problem = size_problem({"goal_features": goal_features})  # before torch builds a network of that width
    if problem:
        raise PolicyCheckpointError(f"{directory / 'config.json'}: {problem}; the file is damaged or was edited: "
                                    "retrain with `narrated train-policy`")
    space = observation_space(obs_mode, goal_features)
    if obs_mode == "rgb":  # SB3 trains on channel-first images
        image = space["rgb"]
        space = gym.spaces.Dict({**space.spaces,
                                 "rgb": gym.spaces.Box(0, 255, image.shape[::-1][:1] + image.shape[:2], np.uint8)})
    kwargs = policy_kwargs(obs_mode)
    features = kwargs["features_extractor_class"](space)
    q_net = QNetwork(space, gym.spaces.Discrete(len(ACTIONS)), features, features.features_dim, net_arch=[],
                     normalize_images=True)
    try:
        state = load_file(directory / "model.safetensors")
        problem = non_finite_tensor(state)
        if problem:
            raise PolicyCheckpointError(f"{directory / 'model.safetensors'}: {problem} (a diverged training run "
                                        "saves such weights); retrain with `narrated train-policy`, e.g. with a "
                                        "lower --learning-rate")
        q_net.load_state_dict(state)
    except (OSError, RuntimeError, SafetensorError) as error:
        raise PolicyCheckpointError(f"{directory / 'model.safetensors'} is missing, truncated or not this "
                                    f"network's weights ({_first_line(error)}); retrain with "
                                    "`narrated train-policy`") from error
    q_net.eval()
    return Policy(q_net, obs_mode, meta.get("config", {}), task, goal_encoding, goal_features)


def _read_meta(directory: Path) -> dict:
    """The checkpoint's config.json, checked to describe a policy (not, e.g., a reward checkpoint)."""
    meta_path = directory / "config.json"
    if not meta_path.is_file():
        raise PolicyCheckpointError(f"{directory} is not a policy checkpoint (no config.json); train one with "
                                    "`narrated train-policy`")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyCheckpointError(f"{meta_path} is not valid JSON ({error}); retrain with "
                                    "`narrated train-policy`") from error
    if not isinstance(meta, dict) or meta.get("obs_mode") not in OLDEST_READABLE:
        raise PolicyCheckpointError(f"{directory} is not a policy checkpoint (its config.json names no obs_mode "
                                    "of object or rgb; a reward-detector checkpoint?); give a folder written by "
                                    "`narrated train-policy`")
    return meta


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
