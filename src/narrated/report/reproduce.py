"""`narrated reproduce`: the whole method end to end on built-in defaults, with an HTML report.

Stages (each cached under ``OUT/stages/<name>`` by its configuration; see `narrated.report.stages`):

1. ``data``      generate the narrated demonstration videos (14 by default, as in the paper);
2. ``rewards``   pretrain on the biased static set, fine-tune with hard negatives, RandomNeg and
                 HardNeg-from-scratch, and measure Table 1 (seen and unseen objects);
3. ``figures``   retrieval, attention and score-over-time figures;
4. ``quality``   the reward-quality benchmark (`narrated benchmark reward-quality`) of the HardNeg-from-scratch
                 checkpoints and of the shipped one: progress alignment, counterfactuals, near misses, rollout
                 ranking, Fig. 4 top-5 precision, a confusion matrix and progress curves;
5. ``policies``  train and evaluate the policies (Table 2, learning curves, ablation);
6. ``relations`` one ObjectPolicyNet for all six relations (Table 2b, per-relation learning curves, one
                 rollout video per relation);
7. ``report``    ``OUT/report/index.html``: tables beside the paper's, figures, rollout videos,
                 commands, seeds, versions and each stage's wall time.

``--budget quick`` (the default; ``--quick`` for short) uses smaller budgets so that the run fits in
about 15 minutes on 2 cores; the report says which. ``--budget full`` (``--full``) uses the paper's. The
budgets are typed (`narrated.report.budget`): each stage runs the same function as its command, with that
command's own config. ``--executor ray`` trains the policy stages' runs as Ray tasks (`narrated.executors`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Literal

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from narrated import __version__
from narrated.atomic import atomic_path, write_json
from narrated.cachekeys import files_digest
from narrated.config.benchmark_reward_quality import Config as QualityConfig
from narrated.config.reproduce import STAGES, Config
from narrated.demos.dataset import NVDDataset
from narrated.errors import mask_secrets
from narrated.executors import Resources, make_executor
from narrated.goals import RELATIONS
from narrated.policy import benchmark as policy_benchmark
from narrated.policy import reward_quality
from narrated.policy.instruct import DEFAULT_POLICY, instruct
from narrated.policy.instruct import Config as InstructConfig
from narrated.progressbar import PREFIX, PlainProgress, duration, interactive
from narrated.report.budget import Budget, DataBudget, PolicyBudget, make_budget
from narrated.report.html import Table
from narrated.report.results import (
    QUALITY_FIGURE,
    QUALITY_SCRATCH,
    QUALITY_SHIPPED,
    DataResult,
    FiguresResult,
    QualityResult,
    ReportResult,
    RewardsResult,
    SectionResult,
)
from narrated.report.stages import Stage, run_pipeline
from narrated.report.summary import build_report
from narrated.reward.benchmark import bias_sweep, demonstration_dataset, run_seed, summarise
from narrated.reward.detector import DEFAULT_CHECKPOINT, RewardDetector
from narrated.reward.figures import draw_all
from narrated.reward.quality.figures import draw_confusion, draw_progress_curves
from narrated.reward.quality.near_miss import retrieval_precision
from narrated.reward.report import write_outputs

#: Data (not code) that decides a stage's output: its files' digest is part of the key. The quality stage
#: measures the shipped reward checkpoint and ranks rollouts of the shipped policy.
DATA = {"quality": (DEFAULT_CHECKPOINT, DEFAULT_POLICY)}
#: Processes the data stage generates its videos in: the 2 cores the quick budget is sized for (the videos are the
#: same with any count). It was one process: 137 s of the quick run's ~13 min on 2 cores (issue 20).
DATA_WORKERS = 2
ESTIMATES_S = {"data": 150, "rewards": 240, "figures": 40, "quality": 75, "policies": 300, "relations": 240,
               "report": 5}


def run(config: Config, budget: Budget | None = None) -> None:
    """Run (or resume) the pipeline with a progress display, then print where the report is.

    The display is rich's bars on a terminal and plain lines otherwise (`narrated.progressbar`): a line when
    each stage starts, every 30 s while it runs and when it ends. `budget` replaces the built-in one that
    ``config.budget`` names (for tests and custom runs).
    """
    console = Console()
    stages = build_stages(config, budget)
    display = _StageBars(stages, console) if interactive() else _StageLines(stages)
    # The report is cheap and lives outside its stage folder: always rewrite it.
    force = tuple(dict.fromkeys((*config.force, "report")))
    with display:
        results = run_pipeline(stages, Path(config.out) / "stages", force=force, on_progress=display.on_progress,
                               version=__version__, anchor=Path(config.out))
    for name, result in results.items():
        state = "cached" if result.cached else "ran"
        console.print(f"{name:<9} {state:>6}  {result.wall_s:7.1f} s")
    console.print(f"[bold green]report:[/] {escape(mask_secrets(str(results['report'].results.index)))}")


class _StageBars:
    """reproduce's display on a terminal: one rich bar per stage and the time left in all."""

    def __init__(self, stages: list[Stage], console: Console) -> None:
        self.progress = Progress(
            TextColumn("[bold]{task.fields[stage]:<9}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            TextColumn("· about {task.fields[left]} left in all"),
            console=console,
        )
        self.tasks = {s.name: self.progress.add_task(s.name, total=1.0, stage=s.name, left="?") for s in stages}

    def __enter__(self) -> _StageBars:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)

    def on_progress(self, name: str, fraction: float, left: float) -> None:
        self.progress.update(self.tasks[name], completed=fraction)
        for task in self.tasks.values():
            self.progress.update(task, left=duration(left))


class _StageLines:
    """reproduce's display in a log: plain lines per stage (`narrated.progressbar.PlainProgress`): when it
    starts, every 30 s while it runs (with its estimate of the time left until it has reported some
    progress), when it ends, and one line for a stage that is cached."""

    def __init__(self, stages: list[Stage]) -> None:
        self.estimates = {s.name: s.estimate_s for s in stages}
        self.count = len(stages)
        self.position = {s.name: index + 1 for index, s in enumerate(stages)}
        self.current: tuple[str, PlainProgress] | None = None
        self.finished: set[str] = set()

    def __enter__(self) -> _StageLines:
        # Before the first stage's line: its cache key (the code it reaches) takes a moment to compute.
        print(f"{PREFIX} reproduce: {self.count} stages ({', '.join(self.position)}); checking which are cached",
              flush=True)
        return self

    def __exit__(self, kind: type | None, *exc: object) -> None:
        if self.current is not None:
            self.current[1].close("done" if kind is None else "stopped")
            self.current = None

    def on_progress(self, name: str, fraction: float, left: float) -> None:
        if name in self.finished:  # a stage that reported 1.0 itself is reported done once more by the pipeline
            return
        if self.current is not None and self.current[0] != name:
            self.current[1].close()
            self.current = None
        if self.current is None:
            desc, note = f"stage {self.position[name]}/{self.count} {name}", f"about {duration(left)} left in all"
            if fraction >= 1.0:  # a cached stage reports only that it is done
                print(f"{PREFIX} {desc}: cached, {note}", flush=True)
                self.finished.add(name)
                return
            self.current = (name, PlainProgress(total=1.0, desc=desc, unit="%", expected_s=self.estimates[name],
                                                note=note))
        self.current[1].set(fraction, note="")
        if fraction >= 1.0:
            self.current[1].close()
            self.current = None
            self.finished.add(name)


@dataclass(frozen=True)
class Shared:
    """What every stage runner gets besides its own budget: the shared cache folder and the executor."""

    cache: Path
    budget: Literal["quick", "full"]
    seed: int
    executor: str = "local"
    ray_address: str | None = None


def build_stages(config: Config, budget: Budget | None = None):
    """The pipeline's stages for this configuration (and `budget`, default the one `config.budget` names)."""
    budget = make_budget(config.budget, config.seed) if budget is None else budget
    shared = Shared(Path(config.out) / "cache", budget.name, config.seed, config.executor, config.ray_address)
    parts = {"data": budget.data, "rewards": budget.rewards, "figures": {}, "quality": budget.quality,
             "policies": budget.policies, "relations": budget.relations, "report": {}}
    runners = {"data": _data, "rewards": _rewards, "figures": _figures, "quality": _quality, "policies": _policies,
               "relations": _relations, "report": _report}
    results = {"data": DataResult, "rewards": RewardsResult, "figures": FiguresResult, "quality": QualityResult,
               "policies": SectionResult, "relations": SectionResult, "report": ReportResult}
    depends = {"data": (), "rewards": ("data",), "figures": ("rewards",), "quality": ("rewards",),
               "policies": ("rewards",), "relations": ("rewards",),
               "report": ("data", "rewards", "figures", "quality", "policies", "relations")}
    scale = 4 if budget.name == "full" else 1
    # The key holds each stage's own budget, the base seed, the mode and the digest of the data it reads; not
    # where the cache is.
    return [Stage(name, partial(runners[name], parts[name], shared),
                  {"budget": parts[name], "seed": config.seed, "mode": budget.name}
                  | ({"data": files_digest(*DATA[name])} if name in DATA else {}), depends[name],
                  ESTIMATES_S[name] * scale, result_type=results[name])
            for name in STAGES]


# ---------------------------------------------------------------------------------------------- stages


def _data(budget: DataBudget, shared: Shared, ctx) -> DataResult:
    """Generate the demonstration videos of every reward seed (into the shared cache)."""
    datasets, videos, demos, success = [], 0, 0, 0
    for index in range(budget.seeds):
        path = demonstration_dataset(shared.cache, budget.videos, shared.seed + index, progress=False,
                                     workers=DATA_WORKERS)
        data = NVDDataset(path)
        found = [d for e in data.episodes for d in e["gt_demos"]]
        videos, demos, success = videos + len(data), demos + len(found), success + sum(d["success"] for d in found)
        datasets.append(str(path))
        ctx.advance((index + 1) / budget.seeds)
    example = NVDDataset(datasets[0])
    first = example.video_ids[0]
    return DataResult(datasets, videos, demos, success, str(example.video_path(first)),
                      [c.text for c in example.narration(first)[:6]])


def _rewards(budget, shared: Shared, ctx) -> RewardsResult:
    """Train Pretrained / RandomNeg / HardNeg / HardNeg-scratch per seed and measure Table 1."""
    config = replace(budget, out=ctx.folder, cache=shared.cache)
    began = time.perf_counter()
    per_seed = []
    for seed in range(config.seeds):
        per_seed.append(run_seed(config, shared.seed + seed))
        ctx.advance((seed + 1) / (config.seeds + 1))
    sweep = bias_sweep(config) if config.sweep else []
    rows = summarise(per_seed)
    write_outputs(ctx.folder, rows, sweep, config, time.perf_counter() - began)
    first = ctx.folder / f"seed{shared.seed}"
    scratch = [str(ctx.folder / f"seed{shared.seed + seed}" / "hardneg_scratch") for seed in range(config.seeds)]
    return RewardsResult(rows, sweep, str(ctx.folder / "table.csv"), str(ctx.folder / "table1.png"),
                         str(first / "pretrained"), str(first / "hardneg"), scratch)


def _figures(budget: dict, shared: Shared, ctx) -> FiguresResult:
    rewards: RewardsResult = ctx.inputs["rewards"]
    paths = draw_all(Path(rewards.pretrained), Path(rewards.hardneg), ctx.folder, cache=shared.cache)
    return FiguresResult([str(p) for p in paths])


def _quality(budget: QualityConfig, shared: Shared, ctx) -> QualityResult:
    """The reward-quality benchmark (`narrated.policy.reward_quality`) of the rewards stage's HardNeg-from-scratch
    checkpoints (one per training seed) and of the shipped checkpoint, on the same held-out sets; the Fig. 4
    top-5 also of the rewards stage's HardNeg (the figure's model); a confusion matrix per model and the
    progress curves of the first trained checkpoint."""
    rewards: RewardsResult = ctx.inputs["rewards"]
    config = replace(budget, out=ctx.folder, cache=shared.cache, checkpoints=tuple(rewards.hardneg_scratch))
    jobs = [(config, split) for split in config.splits]
    sets: list[reward_quality.HeldOut] = [None] * len(jobs)
    # One process per split: the held-out teacher videos are most of the stage's time.
    with make_executor("local", len(jobs)) as executor:
        for index, held in executor.map(_held_out_job, jobs, Resources(cpus=1)):
            sets[index] = held
    ctx.advance(0.5)
    models = {QUALITY_SCRATCH: (config, "scratch"), QUALITY_SHIPPED: (replace(config, checkpoints=()), "shipped")}
    tables, retrieval, records = {}, {}, []
    for index, (name, (model_config, stem)) in enumerate(models.items()):
        measured = reward_quality.measure(model_config, sets)
        header, rows = reward_quality.table_rows(measured, config.splits)
        tables[name] = Table(header, rows, f"{name} ({len(measured.checkpoints)} checkpoint(s))")
        retrieval[name] = {relation: list(measured.rows[("Fig. 4 top-5 precision", "seen", relation)])
                           for relation in RELATIONS}
        write_json(ctx.folder / f"reward_quality_{stem}.json", reward_quality.to_json(measured, model_config))
        with atomic_path(ctx.folder / f"reward_quality_{stem}.md") as tmp:
            tmp.write_text(reward_quality.markdown(measured, config.splits), encoding="utf-8")
        records += [str(ctx.folder / f"reward_quality_{stem}.{suffix}") for suffix in ("json", "md")]
        ctx.advance(0.5 + 0.2 * (index + 1))
    shown = retrieval_precision(RewardDetector.load(rewards.hardneg), seed=config.seed)
    retrieval[QUALITY_FIGURE] = {relation: [value] for relation, value in shown.items()}
    trained, tracks, images = RewardDetector.load(config.checkpoints[0]), {s.split: s.tracks for s in sets}, []
    for name, detector, stem in ((QUALITY_SCRATCH, trained, "scratch"),
                                 (QUALITY_SHIPPED, RewardDetector.load(), "shipped")):
        path = ctx.folder / f"confusion_{stem}.png"
        draw_confusion(detector, tracks, path, seed=config.seed)
        images.append([str(path), f"Relation confusion, {name}: held-out final frames where only the narrated "
                                  "relation holds, under each relation's sentence; row = true relation, column = "
                                  "the sentence with the highest score - threshold"])
    draw_progress_curves(trained, sets[0].tracks, ctx.folder / "progress_curves.png")
    images.append([str(ctx.folder / "progress_curves.png"),
                   f"Per-frame signals of one held-out {sets[0].split} demonstration per relation, {QUALITY_SCRATCH}"
                   " (first seed): the simulator's true progress, the progress head (where the checkpoint has one) "
                   "and the decision margin score - threshold (scaled to [0, 1])"])
    checkpoints = {QUALITY_SCRATCH: list(config.checkpoints), QUALITY_SHIPPED: [str(DEFAULT_CHECKPOINT)],
                   QUALITY_FIGURE: [rewards.hardneg]}
    counts = {held.split: {"demonstrations": len(held.tracks), "near_miss": len(held.near_miss),
                           "rollouts": len(held.rollouts)} for held in sets}
    return QualityResult(checkpoints, tables, retrieval, counts, config.videos, config.per_relation, config.rollouts,
                         images, records)


def _held_out_job(job: tuple[QualityConfig, str]) -> reward_quality.HeldOut:
    """The held-out sets of one split (`reward_quality.held_out`, read from or written to the cache): a unit of
    `narrated.executors`."""
    return reward_quality.held_out(*job)


def _measure(budget: PolicyBudget, shared: Shared, ctx):
    """`narrated.policy.benchmark.measure` on the stage's config, with R_d's detector from the rewards stage."""
    config = replace(budget.benchmark, output=ctx.folder, detector=Path(ctx.inputs["rewards"].hardneg),
                     executor=shared.executor, ray_address=shared.ray_address)
    return policy_benchmark.measure(config, on_run=lambda fraction: ctx.advance(0.9 * fraction))


def _rollouts(policy_dir: str, sentences: tuple[str, ...], ctx, stem: str) -> list[list[str]]:
    """One rollout video per instruction, carried out by the policy and judged by the stage's detector."""
    detector, videos = RewardDetector.load(ctx.inputs["rewards"].hardneg), []
    for index, sentence in enumerate(sentences):
        path = ctx.folder / f"{stem}_{index}.mp4"
        outcome = instruct(InstructConfig(sentence=sentence, policy=Path(policy_dir), video=path, seed=index),
                           scorer=detector)
        videos.append([str(path), f"\"{sentence}\": success by the rule {outcome['success']}, "
                                  f"reward detector says {outcome['detector']}"])
    return videos


def _section(table, curves: str, caption: str, notes: list[str], videos: list[list[str]]) -> SectionResult:
    """A policy stage's report section: its measured table, its learning curves (if drawn) and videos."""
    images = [[str(table.curves_png), curves]] if table.curves_png else []
    header, rows = table.table()
    return SectionResult([Table(header, rows, caption)], notes, images, videos)


def _policies(budget: PolicyBudget, shared: Shared, ctx) -> SectionResult:
    """Table 2: train each (network, reward) policy, evaluate it on seen and unseen objects, record a few rollouts."""
    table = _measure(budget, shared, ctx)
    shown = [r for r in table.runs if r.group == ("object", "learned", True)] or list(table.runs)
    videos = _rollouts(min(shown, key=lambda r: r.seed).policy_dir, budget.instructions, ctx, "rollout")
    ctx.advance(1.0)
    config = budget.benchmark
    notes = []
    if shared.budget == "quick":
        notes.append(f"Quick budget: {config.timesteps} action selections per ObjectPolicyNet run and "
                     f"{config.rgb_timesteps} per RGBPolicyNet run, {len(config.seeds)} seed(s), "
                     f"{config.test_episodes} test episodes per split (the full run uses more).")
    notes.append(f"RGBPolicyNet trains with batch {config.rgb_batch_size}, not the paper's 512: one 512-image "
                 "gradient step takes about 2.5 s on this CPU; its replayed images are shifted by up to "
                 f"{config.rgb_augment_shift} px (DrQ-style augmentation, not in the paper).")
    return _section(table, "Test success (seen objects) against training episodes",
                    "Success rate by the ground-truth rule (mean ± half the range over seeds), beside the paper's "
                    "Table 2", notes, videos)


def _relations(budget: PolicyBudget, shared: Shared, ctx) -> SectionResult:
    """Table 2b: the six-relation ObjectPolicyNet per reward and seed, per relation; one rollout video each."""
    table = _measure(budget, shared, ctx)
    multi = [r for r in table.runs if r.policy == "multi"]
    chosen = min((r for r in multi if r.reward == "learned"), key=lambda r: r.seed, default=multi[0])
    videos = _rollouts(chosen.policy_dir, budget.instructions, ctx, "relation_rollout")
    ctx.advance(1.0)
    config = budget.benchmark
    notes = [f"{config.relations_timesteps} action selections per six-relation run, {len(config.seeds)} seed(s), "
             f"{config.test_episodes} test episodes per relation and split; R_d uses this run's HardNeg detector."]
    if shared.budget == "quick":
        notes.append("Quick budget: far below Table 2b's (30000 selections, 3 seeds, 200 episodes, both rewards, the "
                     "'in' specialist beside it; see README); a pipeline check, not the measurement.")
    return _section(table, "Test success per relation (seen objects) against training episodes",
                    "Success rate by the ground-truth rule per relation (mean ± half the range over seeds)", notes,
                    videos)


def _report(budget: dict, shared: Shared, ctx) -> ReportResult:
    index = build_report(ctx.inputs, ctx.folder.parent, shared.budget, shared.seed,
                         report_folder=shared.cache.parent / "report")
    return ReportResult(str(index))
