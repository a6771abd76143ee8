"""``narrated benchmark policies``: the paper's Table 2 (and Figure 6's learning curves) on this machine.

Trains every (network, reward) pair for each seed, evaluates each policy by the ground-truth rule on
`test_episodes` seen and unseen test episodes, and prints mean +- spread (half the min-max range over
seeds) beside the paper's numbers. Writes ``table.csv`` (one row per run, appended as runs finish, so
a cut-short benchmark keeps what it measured), ``learning_curves.png`` and, with ``--ablation``, the
binary-only vs shaped comparison for ObjectPolicyNet with R_gt.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from narrated.errors import ConfigError, NarratedError
from narrated.policy.envs.tasks import RELATION_WEIGHTS

PAPER = {
    ("object", "oracle"): (0.96, 0.78),
    ("object", "learned"): (0.88, 0.50),
    ("rgb", "oracle"): (0.71, 0.27),
    ("rgb", "learned"): (0.71, 0.40),
}
NET_NAMES = {"object": "ObjectPolicyNet", "rgb": "RGBPolicyNet"}
REWARD_NAMES = {"oracle": "R_gt", "learned": "R_d"}


@dataclass(frozen=True)
class Config:
    """Reproduce Table 2: success of trained policies on seen and unseen objects."""

    task: Literal["in", "relations"] = "in"
    """"in": the paper's Table 2; "relations": Table 2b, one ObjectPolicyNet for all six relations per seed and
    reward, success per relation, beside the "in" specialist (see `narrated.policy.table2b`)."""
    relations_timesteps: int = 30_000
    """--task relations: action selections per six-relation run (the specialist gets --timesteps)."""
    specialist: bool = True
    """--task relations: also train the "in" specialist (PlaceObject-v0) for the comparison."""
    relation_weights: tuple[float, ...] | None = RELATION_WEIGHTS
    """--task relations: sampling weights of in, on, behind, in front of, left of, right of (Table 2b's: in and on
    twice as often; pass 1 1 1 1 1 1 for uniform)."""
    detector: Path | None = None
    """--task relations: the reward detector folder of R_d (None: the one shipped in the package)."""
    obs: tuple[str, ...] = ("object", "rgb")
    """Networks to train: object (ObjectPolicyNet) and/or rgb (RGBPolicyNet)."""
    rewards: tuple[str, ...] = ("oracle", "learned")
    """Rewards: oracle (R_gt) and/or learned (R_d)."""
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
    executor: str = "local"
    """Where the runs train: "local" (a fresh process per run) or "ray" (one Ray task per run, 1 CPU; on a
    multi-node cluster --output must be on a file system every node sees)."""
    ray_address: str | None = None
    """With --executor ray: "auto", "ray://host:10001", or None for a local Ray."""
    shaping_scale: float | None = None
    """Shaping return per metre gained towards the goal; None: the reward provider's (R_gt 20, R_d 5)."""


def run(config: Config) -> None:
    """The `narrated benchmark policies` command."""
    import csv
    import time

    from narrated.executors import Resources, check_executor, make_executor

    check_executor(config.executor, config.ray_address)
    if config.executor == "ray":  # the tasks may run in another folder: give them absolute paths
        config = replace(config, output=Path(config.output).resolve())
    out = Path(config.output)
    out.mkdir(parents=True, exist_ok=True)
    if config.task == "relations":
        from narrated.policy.envs.tasks import weights_problem
        from narrated.policy.table2b import run_table

        problem = weights_problem(config.relation_weights)
        if problem:
            raise ConfigError(f"--relation-weights: {problem}")
        if len(config.obs) != 1:
            raise ConfigError("--task relations trains one network at a time: pass --obs object or --obs rgb")
        obs = config.obs[0]
        run_table(config.rewards, config.seeds, config.relations_timesteps, config.timesteps, out,
                  config.test_episodes, config.curve_every, config.curve_episodes, config.workers,
                  specialist=config.specialist, obs=obs, shaping_scale=config.shaping_scale,
                  relation_weights=config.relation_weights, detector=None if config.detector is None
                  else str(config.detector), executor=config.executor, ray_address=config.ray_address)
        return
    jobs = [(obs, reward, True, seed) for obs in config.obs for reward in config.rewards for seed in config.seeds]
    if config.ablation:
        jobs += [("object", "oracle", False, seed) for seed in config.seeds[: config.ablation_seeds or None]]
    jobs.sort(key=lambda job: job[0] != "rgb")  # the long RGB runs first, so the workers finish together
    started = time.time()
    rows, curves, failures = [], {}, []
    with (out / "table.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["net", "reward", "shaped", "seed", "timesteps", "seen", "unseen", "train_s", "peak_rss_gb"])
        # A fresh process per local run (its own peak RSS); one Ray task per run with --executor ray.
        with make_executor(config.executor, config.workers, config.ray_address, maxtasksperchild=1) as executor:
            for _, (row, curve) in executor.map(_run_job, [(config, job) for job in jobs], Resources(cpus=1)):
                if curve is None:  # the run failed: row is [job, traceback]
                    job, trace = row
                    print(f"run failed: {job}\n{trace}", flush=True)
                    failures.append(f"{NET_NAMES.get(job[0], job[0])}({REWARD_NAMES.get(job[1], job[1])}) seed "
                                    f"{job[3]}: {trace.strip().splitlines()[-1]}")
                    continue
                writer.writerow(row)
                handle.flush()
                rows.append(row)
                curves.setdefault(_key(row), []).append(curve)
                print(f"{row[0]}({row[1]}{'' if row[2] else ', binary'}) seed {row[3]}: seen {row[5]:.3f} unseen "
                      f"{row[6]:.3f} ({row[7]} s, peak RSS {row[8]:.2f} GB)", flush=True)
    rows.sort(key=lambda r: (list(NET_NAMES.values()).index(r[0]), r[1] != "R_gt", not r[2], r[3]))
    _print_table(rows, time.time() - started, out / "table.md")
    if config.curve_every:
        _plot(curves, out / "learning_curves.png")
    if failures:
        raise BenchmarkError(f"{len(failures)} of {len(jobs)} runs failed ({'; '.join(failures)}); table.csv holds "
                             f"the {len(rows)} that finished")


class BenchmarkError(NarratedError):
    """Some of a benchmark's runs failed (the others' rows are kept)."""

    exit_code = 1


def _key(row: list) -> tuple[str, str, bool]:
    inverse_net = {v: k for k, v in NET_NAMES.items()}
    inverse_reward = {v: k for k, v in REWARD_NAMES.items()}
    return inverse_net[row[0]], inverse_reward[row[1]], row[2]


def _run_job(args) -> tuple[list, list | None]:
    """One run in a worker; (row, curve), or (the error, None) if it failed (the other runs go on)."""
    import traceback

    try:
        return _train_and_evaluate(*args)
    except Exception:  # noqa: BLE001  (reported by the parent, which keeps the other runs' rows)
        return [args[1], traceback.format_exc()], None


def _train_and_evaluate(config: Config, job: tuple) -> tuple[list, list]:
    """Train and evaluate one (network, reward, shaped, seed) run; its table row and learning curve."""
    import resource

    import torch

    from narrated.policy.checkpoint import load_policy
    from narrated.policy.envs.place import PlaceObjectEnv
    from narrated.policy.evaluate import evaluate
    from narrated.policy.train import Config as TrainConfig
    from narrated.policy.train import train

    obs, reward, shaped, seed = job
    torch.set_num_threads(1)
    rgb = obs == "rgb"
    steps = config.rgb_timesteps if rgb else config.timesteps
    train_config = TrainConfig(
        obs=obs, reward=reward, shaped=shaped, timesteps=steps, seed=seed, eval_every=config.curve_every,
        eval_episodes=config.curve_episodes, output=Path(config.output) / "policies", runs_dir=Path("runs"),
        progress=False, checkpoint_every=0, gradient_steps=config.rgb_gradient_steps if rgb else config.gradient_steps,
        batch_size=config.rgb_batch_size if rgb else TrainConfig.batch_size, shaping_scale=config.shaping_scale,
        augment_shift=config.rgb_augment_shift if rgb else 0,
    )
    result = train(train_config)
    policy = load_policy(result.policy_dir)
    success = {}
    for split in ("seen", "unseen"):
        env = PlaceObjectEnv(obs_mode=obs, split=split)
        success[split] = evaluate(policy.act, env, config.test_episodes)
        env.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    row = [NET_NAMES[obs], REWARD_NAMES[reward], shaped, seed, steps, success["seen"], success["unseen"],
           round(result.wall_s), round(peak, 2)]
    return row, result.curve


def _print_table(rows: list, wall_s: float, markdown: Path | None = None) -> None:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Table 2 (measured in {wall_s / 60:.1f} min)")
    for column in ("policy", "seen", "unseen", "paper seen", "paper unseen", "seeds", "train s", "peak RSS GB"):
        table.add_column(column)
    lines = ["| " + " | ".join(column.header for column in table.columns) + " |",
             "|" + "---|" * len(table.columns)]
    groups: dict[tuple, list] = {}
    for row in rows:
        groups.setdefault((row[0], row[1], row[2]), []).append(row)
    for (net, reward, shaped), group in groups.items():
        cells = []
        for column in (5, 6):
            values = np.array([r[column] for r in group], dtype=float)
            cells.append(f"{values.mean():.3f} ± {(values.max() - values.min()) / 2:.3f}")
        paper = PAPER[_key(group[0])[:2]] if shaped else ("-", "-")
        train_s = ", ".join(str(r[7]) for r in group)
        cells = [f"{net}({reward}{'' if shaped else ', binary'})", *cells, *map(str, paper), str(len(group)),
                 train_s, f"{max(r[8] for r in group):.2f}"]
        table.add_row(*cells)
        lines.append("| " + " | ".join(cells) + " |")
    Console(width=160).print(table)
    if markdown is not None:
        markdown.write_text(f"Measured in {wall_s / 60:.1f} min.\n\n" + "\n".join(lines) + "\n")


def _plot(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figure, axis = plt.subplots(figsize=(6, 4))
    for (obs, reward, shaped), runs in curves.items():
        runs = [r for r in runs if r]
        if not runs:
            continue
        length = min(len(r) for r in runs)
        episodes = [p[0] for p in runs[0][:length]]
        success = np.array([[p[1] for p in r[:length]] for r in runs])
        label = f"{NET_NAMES[obs]}({REWARD_NAMES[reward]}{'' if shaped else ', binary'})"
        axis.plot(episodes, success.mean(0), marker="o", label=label)
        axis.fill_between(episodes, success.min(0), success.max(0), alpha=0.2)
    axis.set_xlabel("training episodes")
    axis.set_ylabel("test success (seen objects)")
    axis.set_ylim(0, 1)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
