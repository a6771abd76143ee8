"""``narrated benchmark policies``: the paper's Table 2 (and Figure 6's learning curves) on this machine.

Trains every (network, reward) pair for each seed, evaluates each policy by the ground-truth rule on
`test_episodes` seen and unseen test episodes, and prints mean +- spread (half the min-max range over
seeds) beside the paper's numbers. Writes ``table.csv`` (one row per run, appended as runs finish, so
a cut-short benchmark keeps what it measured), ``learning_curves.png`` and, with ``--ablation``, the
binary-only vs shaped comparison for ObjectPolicyNet with R_gt.

`measure` is the one orchestration of Table 2 and Table 2b (`narrated.policy.table2b`): the command and
`narrated reproduce` both call it and get a `Table2` of typed runs back.
"""

from __future__ import annotations

import csv
import resource
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table

from narrated.config.benchmark_policies import Config
from narrated.config.choices import ObsMode, RewardKind
from narrated.errors import BenchmarkError, ConfigError
from narrated.executors import Resources, check_executor, make_executor
from narrated.policy import table2b
from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.tasks import EPISODE_STEPS, weights_problem
from narrated.policy.evaluate import evaluate_in, load_scorer
from narrated.policy.table2b import (
    REACH_LEVEL,
    REWARD_NAMES,
    cell,
    device,
    selections_to_reach,
)
from narrated.policy.train import Config as TrainConfig
from narrated.policy.train import train
from narrated.progressbar import PlainProgress, interactive

__all__ = ["BenchmarkError", "Config", "PolicyRun", "Table2", "measure", "plot_curves", "run", "table_rows"]

PAPER = {
    ("object", "oracle"): (0.96, 0.78),
    ("object", "learned"): (0.88, 0.50),
    ("rgb", "oracle"): (0.71, 0.27),
    ("rgb", "learned"): (0.71, 0.40),
}
NET_NAMES = {"object": "ObjectPolicyNet", "rgb": "RGBPolicyNet"}


CSV_HEADER = ["net", "reward", "shaped", "seed", "timesteps", "seen", "unseen", "train_s", "peak_rss_gb"]
TABLE_HEADER = ["policy", "seen", "unseen", "paper seen", "paper unseen", "seeds", "train s", "peak RSS GB"]


@dataclass(frozen=True)
class PolicyRun:
    """One trained Table 2 policy and its success by the ground-truth rule.

    Attributes:
        obs: "object" (ObjectPolicyNet) or "rgb" (RGBPolicyNet).
        reward: "oracle" (R_gt), "learned" (R_d) or "learned-dense" (R_d+progress).
        shaped: shaped reward (False: the binary-only ablation).
        seed: training seed.
        timesteps: action selections trained.
        seen, unseen: success on the test episodes of seen and of unseen objects.
        train_s: training wall time (s).
        peak_rss_gb: the run's peak resident memory.
        curve: the learning curve, (training episodes, seen success) pairs.
        policy_dir: where the policy was saved.
    """

    obs: str
    reward: str
    shaped: bool
    seed: int
    timesteps: int
    seen: float
    unseen: float
    train_s: float
    peak_rss_gb: float
    curve: tuple[tuple[int, float], ...] = ()
    policy_dir: str = ""

    @property
    def group(self) -> tuple[str, str, bool]:
        """The table row the run belongs to: (obs, reward, shaped)."""
        return self.obs, self.reward, self.shaped

    @property
    def name(self) -> str:
        """The row's name, e.g. ``ObjectPolicyNet(R_d)``."""
        return f"{NET_NAMES[self.obs]}({REWARD_NAMES[self.reward]}{'' if self.shaped else ', binary'})"

    def csv_row(self) -> list:
        """Its line of ``table.csv`` (`CSV_HEADER`)."""
        return [NET_NAMES[self.obs], REWARD_NAMES[self.reward], self.shaped, self.seed, self.timesteps, self.seen,
                self.unseen, round(self.train_s), round(self.peak_rss_gb, 2)]


@dataclass(frozen=True)
class Table2:
    """What `measure` returns: the finished runs (`PolicyRun`, or `table2b.RelationRun` for --task relations),
    the wall time, and the folder holding table.csv / table.md (or table2b.*) and the learning curves."""

    task: str
    runs: tuple
    wall_s: float
    folder: Path

    @property
    def curves_png(self) -> Path | None:
        """The learning-curve figure, if it was drawn."""
        path = self.folder / ("learning_curves.png" if self.task == "in" else "learning_curves_relations.png")
        return path if path.is_file() else None

    def table(self) -> tuple[list[str], list[list[str]]]:
        """(header, rows) of the measured table."""
        if self.task == "in":
            return TABLE_HEADER, table_rows(list(self.runs))
        return table2b.TABLE_HEADER, table2b.table_rows(list(self.runs))


def run(config: Config) -> None:
    """The `narrated benchmark policies` command: `measure` (it prints the table as it goes; in a log, also a
    progress line every 30 s, since one run can take many minutes)."""
    if interactive():
        measure(config)
        return
    with PlainProgress(total=1.0, desc="policy runs", unit="%") as lines:
        measure(config, on_run=lines.set)


def measure(config: Config, on_run: Callable[[float], None] | None = None) -> Table2:
    """Train and evaluate every run of Table 2 (or Table 2b with ``task="relations"``) through the --executor.

    Rows are appended to the folder's CSV as runs finish and the table is printed and written at the end;
    `on_run` is called with the fraction of runs done. Raises `BenchmarkError` (after writing the finished
    rows) if any run failed.
    """
    check_executor(config.executor, config.ray_address, config.gpus_per_run)
    if config.executor == "ray":  # the tasks may run in another folder: give them absolute paths
        config = replace(config, output=Path(config.output).resolve())
    Path(config.output).mkdir(parents=True, exist_ok=True)
    started = time.time()
    runs = _measure_relations(config, on_run) if config.task == "relations" else _measure_in(config, on_run)
    return Table2(config.task, tuple(runs), time.time() - started, Path(config.output))


def _measure_relations(config: Config, on_run) -> list:
    problem = weights_problem(config.relation_weights)
    if problem:
        raise ConfigError(f"--relation-weights: {problem}")
    if len(config.obs) != 1:
        raise ConfigError("--task relations trains one network at a time: pass --obs object or --obs rgb")
    return table2b.run_table(config.rewards, config.seeds, config.relations_timesteps, config.timesteps,
                           config.output, config.test_episodes, config.curve_every, config.curve_episodes,
                           config.workers,
                           specialist=config.specialist, obs=config.obs[0], shaping_scale=config.shaping_scale,
                           progress_scale=config.progress_scale,
                           relation_weights=config.relation_weights, on_run=on_run,
                           detector=None if config.detector is None else str(config.detector),
                           executor=config.executor, ray_address=config.ray_address,
                           gpus_per_run=config.gpus_per_run)


#: One Table 2 run: (observation, reward, shaped, seed).
Job = tuple[ObsMode, RewardKind, bool, int]


def _jobs(config: Config) -> list[Job]:
    """(obs, reward, shaped, seed) of every run, the long RGB runs first so that the workers finish together."""
    jobs: list[Job] = [(obs, reward, True, seed) for obs in config.obs for reward in config.rewards
                       for seed in config.seeds]
    if config.ablation:
        jobs += [("object", "oracle", False, seed) for seed in config.seeds[: config.ablation_seeds or None]]
    jobs.sort(key=lambda job: job[0] != "rgb")
    return jobs


def _measure_in(config: Config, on_run) -> list[PolicyRun]:
    out = Path(config.output)
    jobs = _jobs(config)
    started = time.time()
    runs: list[PolicyRun] = []
    failures = []
    with (out / "table.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_HEADER)
        # A fresh process per local run (its own peak RSS); one Ray task per run with --executor ray.
        with make_executor(config.executor, config.workers, config.ray_address, maxtasksperchild=1) as executor:
            resources = Resources(cpus=1, gpus=config.gpus_per_run)
            for _, outcome in executor.map(_run_job, [(config, job) for job in jobs], resources):
                if isinstance(outcome, str):  # the run failed: its traceback
                    print(f"run failed:\n{outcome}", flush=True)
                    failures.append(outcome.strip().splitlines()[-1])
                    continue
                writer.writerow(outcome.csv_row())
                handle.flush()
                runs.append(outcome)
                if on_run is not None:
                    on_run(len(runs) / len(jobs))
                print(f"{outcome.name} seed {outcome.seed}: seen {outcome.seen:.3f} unseen {outcome.unseen:.3f} "
                      f"({outcome.train_s:.0f} s, peak RSS {outcome.peak_rss_gb:.2f} GB)", flush=True)
    order = list(NET_NAMES)
    runs.sort(key=lambda r: (order.index(r.obs), list(REWARD_NAMES).index(r.reward), not r.shaped, r.seed))
    _print_table(runs, time.time() - started, out / "table.md")
    if config.curve_every:
        plot_curves(runs, out / "learning_curves.png")
    if failures:
        raise BenchmarkError(f"{len(failures)} of {len(jobs)} runs failed ({'; '.join(failures)}); table.csv holds "
                             f"the {len(runs)} that finished")
    return runs


def _run_job(args) -> PolicyRun | str:
    """One run in a worker: its `PolicyRun`, or its traceback if it failed (the other runs go on)."""
    try:
        return train_and_evaluate(*args)
    except Exception:  # noqa: BLE001  (reported by the parent, which keeps the other runs' rows)
        return traceback.format_exc()


def train_and_evaluate(config: Config, job: Job) -> PolicyRun:
    """Train one (network, reward, shaped, seed) run of Table 2 and evaluate it on seen and unseen objects."""
    obs, reward, shaped, seed = job
    torch.set_num_threads(1)
    rgb = obs == "rgb"
    steps = config.rgb_timesteps if rgb else config.timesteps
    train_config = TrainConfig(
        obs=obs, reward=reward, shaped=shaped, timesteps=steps, seed=seed, eval_every=config.curve_every,
        eval_episodes=config.curve_episodes, output=Path(config.output) / "policies",
        runs_dir=Path(config.output) / "runs", progress=False, checkpoint_every=0,
        gradient_steps=config.rgb_gradient_steps if rgb else config.gradient_steps,
        batch_size=config.rgb_batch_size if rgb else TrainConfig.batch_size, shaping_scale=config.shaping_scale,
        augment_shift=config.rgb_augment_shift if rgb else 0, device=device(config.gpus_per_run),
        progress_scale=config.progress_scale if reward == "learned-dense" else None,
    )
    result = train(train_config, scorer=load_scorer(reward, config.detector))
    success = evaluate_in(load_policy(result.policy_dir).act, obs, config.test_episodes)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return PolicyRun(obs, reward, shaped, seed, steps, success["seen"], success["unseen"], result.wall_s, peak,
                     tuple((int(episodes), float(success)) for episodes, success in result.curve or ()),
                     str(result.policy_dir))


def table_rows(runs: list[PolicyRun]) -> list[list[str]]:
    """Table 2's rows (`TABLE_HEADER`), one per (network, reward, shaped), in the order of `runs`."""
    groups: dict[tuple, list[PolicyRun]] = {}
    for run_ in runs:
        groups.setdefault(run_.group, []).append(run_)
    rows = []
    for (obs, reward, shaped), group in groups.items():
        paper = PAPER.get((obs, reward), ("-", "-")) if shaped else ("-", "-")
        rows.append([group[0].name, cell([r.seen for r in group]), cell([r.unseen for r in group]),
                     *map(str, paper), str(len(group)), ", ".join(str(round(r.train_s)) for r in group),
                     f"{max(r.peak_rss_gb for r in group):.2f}"])
    return rows


def _print_table(runs: list[PolicyRun], wall_s: float, markdown: Path | None = None) -> None:
    table = Table(title=f"Table 2 (measured in {wall_s / 60:.1f} min)")
    for column in TABLE_HEADER:
        table.add_column(column)
    rows = table_rows(runs)
    for row in rows:
        table.add_row(*row)
    Console(width=160).print(table)
    if markdown is not None:
        lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        lines += _speed_lines(runs)
        markdown.write_text(f"Measured in {wall_s / 60:.1f} min.\n\n" + "\n".join(lines) + "\n")


def _speed_lines(runs: list[PolicyRun]) -> list[str]:
    """Markdown lines of the learning speed: action selections until each run's seen curve reaches REACH_LEVEL."""
    runs = [run_ for run_ in runs if run_.curve]
    if not runs:
        return []
    lines = ["", f"Learning speed (seen test success on the curve; action selections until it first reaches "
             f"{REACH_LEVEL})", "", f"| policy | seed | selections to {REACH_LEVEL} |", "|---|---|---|"]
    for run_ in runs:
        reached = selections_to_reach([(episodes * EPISODE_STEPS, value) for episodes, value in run_.curve])
        lines.append(f"| {run_.name} | {run_.seed} | {'not reached' if reached is None else reached} |")
    return lines


def plot_curves(runs: list[PolicyRun], path: Path) -> None:
    """Seen test success against training episodes, one line per table row (mean, min-max band over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    groups: dict[tuple, list[PolicyRun]] = {}
    for run_ in runs:
        if run_.curve:
            groups.setdefault(run_.group, []).append(run_)
    figure, axis = plt.subplots(figsize=(6, 4))
    for group in groups.values():
        length = min(len(r.curve) for r in group)
        episodes = [p[0] for p in group[0].curve[:length]]
        success = np.array([[p[1] for p in r.curve[:length]] for r in group])
        axis.plot(episodes, success.mean(0), marker="o", label=group[0].name)
        axis.fill_between(episodes, success.min(0), success.max(0), alpha=0.2)
    axis.set_xlabel("training episodes")
    axis.set_ylabel("test success (seen objects)")
    axis.set_ylim(0, 1)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
