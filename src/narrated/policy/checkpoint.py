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

#: 2: the object observation grew from 16 to 20 features (table-plane offsets); version-1 object policies do not load.
#: 3: the container's offset is read from its footprint (`container_footprint_centre`), not a fixed plane.
#: 4: the RGB observation comes from `observation_camera`, anti-aliased; object observations are unchanged, so
#: format-3 object policies still load.
FORMAT_VERSION = 4
#: The oldest format each observation mode still reads.
OLDEST_READABLE = {"object": 3, "rgb": 4}


@dataclass
class Policy:
    """A greedy Q-network policy.

    Attributes:
        q_net: the SB3 ``QNetwork`` (features extractor + Q head).
        obs_mode: "object" or "rgb".
        config: the training configuration it was saved with.
    """

    q_net: object
    obs_mode: str
    config: dict

    def act(self, observation) -> int:
        """The greedy action for one observation."""
        import torch

        with torch.no_grad():
            if self.obs_mode == "rgb":
                tensor = {
                    "rgb": torch.as_tensor(np.asarray(observation["rgb"]), dtype=torch.float32)[None],  # scaled by SB3
                    "step": torch.as_tensor(np.asarray(observation["step"]), dtype=torch.float32)[None],
                }
            else:
                tensor = torch.as_tensor(np.asarray(observation), dtype=torch.float32)[None]
            return int(self.q_net(tensor).argmax(dim=1)[0])


def save_policy(model, directory: str | Path, obs_mode: str, config: dict) -> Path:
    """Write the model's Q network and its configuration to `directory`."""
    from safetensors.torch import save_file

    from narrated import __version__

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.q_net.state_dict().items()}
    save_file(state, directory / "model.safetensors")
    meta = {"format_version": FORMAT_VERSION, "narrated_version": __version__, "obs_mode": obs_mode,
            "config": config}
    (directory / "config.json").write_text(json.dumps(meta, indent=2, default=str))
    return directory


def load_policy(directory: str | Path) -> Policy:
    """Rebuild a saved policy (see `save_policy`)."""
    import gymnasium as gym
    from safetensors.torch import load_file
    from stable_baselines3.dqn.policies import QNetwork

    from narrated.policy.envs.place import ACTIONS, observation_space
    from narrated.policy.nets import policy_kwargs

    directory = Path(directory)
    meta_path = directory / "config.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"{directory} is not a policy checkpoint (no config.json); train one with "
                                "`narrated train-policy`")
    meta = json.loads(meta_path.read_text())
    obs_mode = meta.get("obs_mode")
    version = meta.get("format_version")
    oldest = OLDEST_READABLE.get(obs_mode, FORMAT_VERSION)
    if not isinstance(version, int) or not oldest <= version <= FORMAT_VERSION:
        raise ValueError(f"{directory} has checkpoint format {version}; this version reads {obs_mode!r} policies "
                         f"of formats {oldest}-{FORMAT_VERSION}; retrain with `narrated train-policy`")
    space = observation_space(obs_mode)
    if obs_mode == "rgb":  # SB3 trains on channel-first images
        image = space["rgb"]
        space = gym.spaces.Dict({"rgb": gym.spaces.Box(0, 255, image.shape[::-1][:1] + image.shape[:2], np.uint8),
                                 "step": space["step"]})
    kwargs = policy_kwargs(obs_mode)
    features = kwargs["features_extractor_class"](space)
    q_net = QNetwork(space, gym.spaces.Discrete(len(ACTIONS)), features, features.features_dim, net_arch=[],
                     normalize_images=True)
    q_net.load_state_dict(load_file(directory / "model.safetensors"))
    q_net.eval()
    return Policy(q_net, obs_mode, meta["config"])
