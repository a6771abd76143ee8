"""Policy networks and the DQN of the paper, through Stable-Baselines3's extension points.

* `ObjectPolicyNet`: the object-factorized Q network, fully connected 512, 512, 4 with ReLU. The two
  hidden layers are an SB3 features extractor; SB3's Q head (``net_arch=[]``) is the final 4-way layer.
* `RGBPolicyNet`: 5 convolutions (5x5/2, 5x5/2, 3x3/1, 5x5/2, 3x3/1; 32, 32, 32, 16, 16 channels;
  ReLU) on the 72 x 72 image, the step one-hot concatenated, then 3 fully connected layers (256, 64,
  and SB3's 4-way Q head).
* `PaperDQN`: SB3's DQN with the paper's exploration schedule: 0.8, minus 0.1 every 1000 action
  selections (a staircase, floored at ``exploration_final``).
* `RandomShiftReplayBuffer`: SB3's dict replay buffer whose sampled images are shifted by up to
  ``pad`` pixels (replicate-padded, then cropped back), independently per image, as DrQ (Kostrikov,
  Yarats & Fergus 2021) does for DQN from pixels; acting sees the images unshifted. Not in the paper.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class ObjectPolicyNet(BaseFeaturesExtractor):
    """The two hidden layers (512, 512, ReLU) of the object-factorized Q network."""

    def __init__(self, observation_space: gym.spaces.Box, hidden: int = 512) -> None:
        super().__init__(observation_space, features_dim=hidden)
        inputs = int(observation_space.shape[0])
        self.layers = nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.layers(observations)


class RGBPolicyNet(BaseFeaturesExtractor):
    """The convolutional trunk and first two fully connected layers of the RGB Q network."""

    def __init__(self, observation_space: gym.spaces.Dict, fc: tuple[int, int] = (256, 64)) -> None:
        super().__init__(observation_space, features_dim=fc[1])
        image = observation_space["rgb"]
        channels = image.shape[0] if image.shape[0] in (1, 3) else image.shape[-1]
        layers, previous = [], channels
        for out, kernel, stride in ((32, 5, 2), (32, 5, 2), (32, 3, 1), (16, 5, 2), (16, 3, 1)):
            layers += [nn.Conv2d(previous, out, kernel, stride), nn.ReLU()]
            previous = out
        self.convs = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            side = image.shape[1]
            flat = self.convs(torch.zeros(1, channels, side, side)).shape[1]
        # the step one-hot and, for the six-relation task, the goal features join the image features
        self.vector_keys = [key for key in ("step", "goal") if key in observation_space.spaces]
        vectors = sum(int(observation_space[key].shape[0]) for key in self.vector_keys)
        self.fc = nn.Sequential(nn.Linear(flat + vectors, fc[0]), nn.ReLU(), nn.Linear(fc[0], fc[1]), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        image = observations["rgb"]
        if image.shape[-1] == 3:  # channel-last when used without SB3's VecTransposeImage
            image = image.permute(0, 3, 1, 2)
        # SB3 already scales images to [0, 1] when normalize_images is on (the default).
        return self.fc(torch.cat([self.convs(image), *(observations[key] for key in self.vector_keys)], dim=1))


def policy_kwargs(obs_mode: str) -> dict:
    """SB3 ``policy_kwargs`` that make the Q network the paper's net for an observation mode."""
    extractor = {"object": ObjectPolicyNet, "rgb": RGBPolicyNet}[obs_mode]
    return {"features_extractor_class": extractor, "net_arch": []}


def policy_name(obs_mode: str) -> str:
    """SB3 policy class name for an observation mode."""
    return "MultiInputPolicy" if obs_mode == "rgb" else "MlpPolicy"


class PaperDQN(DQN):
    """DQN with a staircase exploration rate: ``max(final, initial - decay * (selections // every))``.

    Args:
        exploration_initial: rate at the start (paper: 0.8).
        exploration_decay: decrement per stair (paper: 0.1).
        exploration_every: action selections per stair (paper: 1000).
        exploration_final: floor.
        *args, **kwargs: passed to `stable_baselines3.DQN`.
    """

    def __init__(self, *args, exploration_initial: float = 0.8, exploration_decay: float = 0.1,
                 exploration_every: int = 1000, exploration_final: float = 0.0, **kwargs) -> None:
        self.staircase = (exploration_initial, exploration_decay, exploration_every, exploration_final)
        super().__init__(*args, exploration_initial_eps=exploration_initial, **kwargs)
        self.exploration_rate = exploration_initial

    def staircase_rate(self, selections: int) -> float:
        """The exploration rate after `selections` action selections."""
        initial, decay, every, final = self.staircase
        return max(final, initial - decay * (selections // every))

    def _on_step(self) -> None:
        super()._on_step()
        self.exploration_rate = self.staircase_rate(self.num_timesteps)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)


def random_shift(images: torch.Tensor, pad: int, rng: np.random.Generator | None = None) -> torch.Tensor:
    """Shift each image of (N, C, H, W) `images` by its own integer offset in [-pad, pad]^2, edges replicated."""
    if pad <= 0:
        return images
    n, _, height, width = images.shape
    padded = torch.nn.functional.pad(images.float(), (pad, pad, pad, pad), mode="replicate")
    draw = rng.integers if rng is not None else np.random.randint
    dy, dx = (torch.as_tensor(draw(0, 2 * pad + 1, size=n)) for _ in range(2))
    rows = dy[:, None] + torch.arange(height)[None]
    cols = dx[:, None] + torch.arange(width)[None]
    shifted = padded[torch.arange(n)[:, None, None], :, rows[:, :, None], cols[:, None, :]]  # (N, H, W, C)
    return shifted.permute(0, 3, 1, 2).to(images.dtype).contiguous()


class RandomShiftReplayBuffer(DictReplayBuffer):
    """A `DictReplayBuffer` whose sampled ``"rgb"`` observations (and next observations) are randomly shifted.

    Offsets come from NumPy's global generator, which SB3 seeds with the model's seed, as it does for
    the buffer's own sampling.

    Args:
        pad: the largest shift in pixels (0: no augmentation).
        *args, **kwargs: passed to `DictReplayBuffer`.
    """

    def __init__(self, *args, pad: int = 4, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.pad = int(pad)

    def _get_samples(self, batch_inds, env=None):
        samples = super()._get_samples(batch_inds, env)
        for observations in (samples.observations, samples.next_observations):
            observations["rgb"] = random_shift(observations["rgb"], self.pad)
        return samples
