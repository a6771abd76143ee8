"""Table 2b: one ObjectPolicyNet for all six relations, success per relation, seen / unseen, R_gt, R_d, R_d+progress.

``narrated benchmark policies --task relations`` trains, for each seed and reward, one policy on
``narrated/PlaceRelation-v0`` (`run_relations`), evaluates it by the ground-truth rule on
`test_episodes` test episodes per relation and split (each relation's own test layouts: the env
restricted to that relation, the one-hot unchanged), and, beside it, the "in" specialist
(``PlaceObject-v0``, the same settings at its own budget) on its own test episodes, drawn from the same
distribution of "in" layouts. Writes ``table2b.csv`` (one row per run and relation, appended as runs
finish), ``table2b.md`` and ``learning_curves_relations.png`` (test success per relation during training).
"""

from __future__ import annotations

import csv
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from narrated.config.choices import Device, ObsMode, RewardKind
from narrated.errors import BenchmarkError
from narrated.executors import ExecutorKind, Resources, make_executor
from narrated.goals import RELATIONS
from narrated.policy.checkpoint import load_policy
from narrated.policy.envs.place import EPISODE_STEPS
from narrated.policy.evaluate import SPLITS, evaluate_in, evaluate_relations, load_scorer, sb3_actor
from narrated.policy.train import Config as TrainConfig
from narrated.policy.train import train
from narrated.seeds import TEST_SEED_START

#: The table's name of each reward.
REWARD_NAMES = {"oracle": "R_gt", "learned": "R_d", "learned-dense": "R_d+progress"}
#: The learning-speed summary's success level: action selections until the curve first reaches it.
REACH_LEVEL = 0.9


@dataclass(frozen=True)
class RelationRun:
    """One trained policy's measured success.

    Attributes:
        policy: "multi" (all six relations) or "specialist" (the "in" task only).
        reward: "oracle" (R_gt), "learned" (R_d) or "learned-dense" (R_d+progress).
        seed: training seed.
        timesteps: action selections trained.
        success: {(relation, split): success rate by the rule}.
        curve: {relation: [(training episodes, seen success)]}, the learning curve.
        train_s: training wall time (s).
        policy_dir: where the policy was saved.
    """

    policy: str
    reward: str
    seed: int
    timesteps: int
    success: dict
    curve: dict = field(default_factory=dict)
    train_s: float = 0.0
    policy_dir: str = ""


def device(gpus_per_run: float) -> Device:
    """The torch device of a run that Ray gave `gpus_per_run` GPUs: "cuda" with a GPU (or a share), else "cpu"."""
    return "cuda" if gpus_per_run > 0 else "cpu"


def train_relations(reward: RewardKind, seed: int, timesteps: int, output: Path, test_episodes: int,
                    obs: ObsMode = "object",
                    curve_every: int = 0, curve_episodes: int = 30, specialist: bool = False,
                    detector: str | None = None, **train_overrides) -> RelationRun:
    """Train and evaluate one run: the six-relation policy, or with `specialist` the "in" task's.

    `detector` is the reward detector folder of R_d (None: the shipped one).
    """
    torch.set_num_threads(1)
    if reward != "learned-dense":  # the progress weight is the dense reward's only
        train_overrides.pop("progress_scale", None)
    config = TrainConfig(task="in" if specialist else "relations", obs=obs, reward=reward, timesteps=timesteps,
                         seed=seed, output=Path(output) / "policies", runs_dir=Path(output) / "runs", progress=False,
                         checkpoint_every=0, **train_overrides)
    callback = None if specialist or not curve_every else RelationCurve(obs, curve_every, curve_episodes,
                                                                         config.goal_encoding)
    result = train(config, scorer=load_scorer(reward, detector), callbacks=[callback.make()] if callback else None)
    policy = load_policy(result.policy_dir)
    if specialist:
        success = {("in", split): value for split, value in evaluate_in(policy.act, obs, test_episodes).items()}
    else:
        success = evaluate_relations(policy.act, obs, test_episodes, goal_encoding=policy.goal_encoding)
    return RelationRun("specialist" if specialist else "multi", reward, seed, timesteps, success,
                       callback.curve if callback else {}, result.wall_s, str(result.policy_dir))


class RelationCurve:
    """An SB3 callback factory: seen test success per relation every `every` action selections (episodes from
    `seed_start`: the test episodes, or ``narrated.seeds.VALIDATION_SEED_START`` where a setting is chosen)."""

    def __init__(self, obs: str, every: int, episodes: int, goal_encoding: str = "onehot",
                 seed_start: int = TEST_SEED_START) -> None:
        self.obs, self.every, self.episodes, self.goal_encoding = obs, every, episodes, goal_encoding
        self.seed_start = seed_start
        self.curve: dict[str, list[tuple[int, float]]] = {r: [] for r in RELATIONS}

    def make(self):
        outer = self

        class Curve(BaseCallback):
            def _on_step(self) -> bool:
                if self.num_timesteps % outer.every < self.training_env.num_envs:
                    for relation in RELATIONS:
                        success = evaluate_relations(sb3_actor(self.model), outer.obs, outer.episodes, (relation,),
                                                     outer.seed_start, outer.goal_encoding,
                                                     splits=("seen",))[relation, "seen"]
                        outer.curve[relation].append((self.num_timesteps // EPISODE_STEPS, success))
                        self.logger.record(f"eval/test_success_seen/{relation}", success)
                return True

        return Curve()


def _run_job(args) -> RelationRun | str:
    try:
        return train_relations(**args)
    except Exception:  # noqa: BLE001  (reported by the parent, which keeps the other runs)
        return traceback.format_exc()


def run_table(rewards: Sequence[RewardKind], seeds: Sequence[int], timesteps: int, specialist_timesteps: int,
              output: Path, test_episodes: int, curve_every: int, curve_episodes: int, workers: int,
              specialist: bool = True, obs: ObsMode = "object", on_run: Callable[[float], None] | None = None,
              executor: ExecutorKind = "local", ray_address: str | None = None, gpus_per_run: float = 0.0,
              **train_overrides) -> list[RelationRun]:
    """All of Table 2b's runs (in `workers` processes, or Ray tasks with ``executor="ray"``); prints and writes
    the table. Failed runs raise at the end."""
    output = Path(output).resolve() if executor == "ray" else Path(output)  # Ray tasks may run elsewhere
    output.mkdir(parents=True, exist_ok=True)
    if gpus_per_run:  # a run given a GPU trains on it
        train_overrides = {**train_overrides, "device": device(gpus_per_run)}
    jobs = [dict(reward=reward, seed=seed, timesteps=timesteps, output=output, test_episodes=test_episodes, obs=obs,
                 curve_every=curve_every, curve_episodes=curve_episodes, **train_overrides)
            for reward in rewards for seed in seeds]
    if specialist:
        overrides = {k: v for k, v in train_overrides.items() if k != "relation_weights"}
        jobs += [dict(reward=reward, seed=seed, timesteps=specialist_timesteps, output=output,
                      test_episodes=test_episodes, obs=obs, specialist=True, **overrides)
                 for reward in rewards for seed in seeds]
    started, runs, failures = time.time(), [], []
    with make_executor(executor, workers, ray_address, maxtasksperchild=1) as pool:
        for _, outcome in pool.map(_run_job, jobs, Resources(cpus=1, gpus=gpus_per_run)):
            if isinstance(outcome, str):
                failures.append(outcome)
                print(f"run failed:\n{outcome}", flush=True)
                continue
            runs.append(outcome)
            _append_csv(output / "table2b.csv", outcome)
            if on_run is not None:
                on_run(len(runs) / len(jobs))
            measured = ", ".join(f"{r}/{s} {v:.3f}" for (r, s), v in outcome.success.items())
            print(f"{outcome.policy} {outcome.reward} seed {outcome.seed}: {measured} ({outcome.train_s:.0f} s)",
                  flush=True)
    wall = time.time() - started
    (output / "table2b.md").write_text(format_table(runs, wall))
    print(format_table(runs, wall))
    if curve_every:
        plot_curves(runs, output / "learning_curves_relations.png")
    if failures:
        last = "; ".join(trace.strip().splitlines()[-1] for trace in failures)
        raise BenchmarkError(f"{len(failures)} of {len(jobs)} Table 2b runs failed ({last}); their tracebacks are "
                             "printed above, table2b.csv holds the runs that finished")
    return runs


def _append_csv(path: Path, run: RelationRun) -> None:
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.writer(handle)
        if new:
            writer.writerow(["policy", "reward", "seed", "timesteps", "relation", "split", "success", "train_s"])
        for (relation, split), value in run.success.items():
            writer.writerow([run.policy, run.reward, run.seed, run.timesteps, relation, split, value,
                             round(run.train_s)])


def cell(values: list[float]) -> str:
    """A table cell: mean ± half the range over seeds, or the value and "(1 seed)" for one seed."""
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.3f} (1 seed)"
    return f"{sum(values) / len(values):.3f} ± {(max(values) - min(values)) / 2:.3f}"


def table_rows(runs: list[RelationRun]) -> list[list[str]]:
    """Table 2b's rows: (policy (reward), split, one cell per relation, average, seeds)."""
    rows = []
    for policy in ("multi", "specialist"):
        for reward in REWARD_NAMES:
            group = [r for r in runs if r.policy == policy and r.reward == reward]
            if not group:
                continue
            label = "ObjectPolicyNet, six relations" if policy == "multi" else 'ObjectPolicyNet, "in" specialist'
            for split in SPLITS:
                cells = [cell([r.success[rel, split] for r in group if (rel, split) in r.success])
                         for rel in RELATIONS]
                averages = [np.mean([r.success[rel, split] for rel in RELATIONS]) for r in group
                            if all((rel, split) in r.success for rel in RELATIONS)]
                rows.append([f"{label} ({REWARD_NAMES[reward]})", split, *cells, cell(averages), str(len(group))])
    return rows


TABLE_HEADER = ["policy", "split", *RELATIONS, "average", "seeds"]


def format_table(runs: list[RelationRun], wall_s: float) -> str:
    """Table 2b as markdown (`table_rows`), with the wall time it took."""
    lines = [f"Table 2b, measured in {wall_s / 60:.1f} min (mean ± half range over seeds; success by the rule)", "",
             "| " + " | ".join(TABLE_HEADER) + " |", "|---" * len(TABLE_HEADER) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(runs)]
    speed = [run for run in runs if run.curve]
    if speed:
        lines += ["", f"Learning speed (the curve: mean seen test success over the six relations; action selections "
                  f"until it first reaches {REACH_LEVEL})", "", "| reward | seed | selections to "
                  f"{REACH_LEVEL} | curve (selections: success) |", "|---|---|---|---|"]
        for run in speed:
            reached = selections_to_reach(mean_curve(run.curve))
            points = ", ".join(f"{steps}: {value:.2f}" for steps, value in mean_curve(run.curve))
            lines.append(f"| {REWARD_NAMES[run.reward]} | {run.seed} | {'not reached' if reached is None else reached} "
                         f"| {points} |")
    return "\n".join(lines) + "\n"


def mean_curve(curve: dict[str, list[tuple[int, float]]]) -> list[tuple[int, float]]:
    """(action selections, mean success over the relations) at each point of a per-relation learning curve
    (`RelationRun.curve`: {relation: [(training episodes, success)]})."""
    length = min((len(points) for points in curve.values()), default=0)
    if not length:
        return []
    first = next(iter(curve.values()))
    return [(first[i][0] * EPISODE_STEPS, float(np.mean([points[i][1] for points in curve.values()])))
            for i in range(length)]


def selections_to_reach(curve, level: float = REACH_LEVEL) -> int | None:
    """The first action selections of a (selections, success) curve at which success reaches `level`; None if
    it never does (a curve is only as fine as its points: the true crossing lies between this point and the one
    before)."""
    return next((steps for steps, value in curve if value >= level), None)


def plot_curves(runs: list[RelationRun], path: Path) -> None:
    """Seen test success per relation against training episodes, one panel per reward (mean over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rewards = [r for r in REWARD_NAMES if any(run.reward == r and run.curve for run in runs)]
    if not rewards:
        return
    figure, axes = plt.subplots(1, len(rewards), figsize=(5 * len(rewards), 3.6), squeeze=False)
    for axis, reward in zip(axes[0], rewards, strict=True):
        group = [run for run in runs if run.reward == reward and run.curve]
        for relation in RELATIONS:
            length = min(len(run.curve[relation]) for run in group)
            if not length:
                continue
            episodes = [p[0] for p in group[0].curve[relation][:length]]
            success = np.array([[p[1] for p in run.curve[relation][:length]] for run in group]).mean(0)
            axis.plot(episodes, success, marker="o", label=relation)
        axis.set_title(f"ObjectPolicyNet, six relations ({REWARD_NAMES[reward]})")
        axis.set_xlabel("training episodes")
        axis.set_ylabel("test success (seen objects)")
        axis.set_ylim(0, 1.02)
        axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
