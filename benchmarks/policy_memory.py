"""Peak resident memory of RGBPolicyNet training with its replay buffer full.

A short benchmark run never fills the 50k-transition RGB buffer (SB3 allocates it lazily), so its peak
RSS understates a long run's. This fills every observation slot, then trains a few steps.

    python benchmarks/policy_memory.py [--batch-size 512] [--buffer-size 50000]
"""

from __future__ import annotations

import argparse
import resource


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--buffer-size", type=int, default=50_000)
    args = parser.parse_args()

    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from narrated.policy.nets import PaperDQN, policy_kwargs, policy_name
    from narrated.policy.train import Config, make_env_fn

    torch.set_num_threads(1)
    env = DummyVecEnv([make_env_fn(Config(obs="rgb"))])
    model = PaperDQN(policy_name("rgb"), env, buffer_size=args.buffer_size, batch_size=args.batch_size,
                     learning_starts=0, policy_kwargs=policy_kwargs("rgb"), device="cpu")
    buffer = model.replay_buffer
    for key in buffer.observations:  # touch every page, as a full buffer would
        buffer.observations[key][:] = 1
        buffer.next_observations[key][:] = 1
    buffer.full = True
    model.learn(25, progress_bar=False)  # 5 gradient steps on the full buffer
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"RGBPolicyNet training, {args.buffer_size} transitions buffered, batch {args.batch_size}: "
          f"peak RSS {peak:.2f} GB (target < 4 GB)")


if __name__ == "__main__":
    main()
