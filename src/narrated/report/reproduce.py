"""`narrated reproduce`: the whole method end to end on built-in defaults, with an HTML report.

Stages (each cached under ``OUT/stages/<name>`` by its configuration; see `narrated.report.stages`):

1. ``data``      generate the narrated demonstration videos (14 by default, as in the paper);
2. ``rewards``   pretrain on the biased static set, fine-tune with hard negatives, RandomNeg and
                 HardNeg-from-scratch, and measure Table 1 (seen and unseen objects);
3. ``figures``   retrieval, attention and score-over-time figures;
4. ``policies``  train and evaluate the policies (Table 2, learning curves, ablation);
5. ``relations`` one ObjectPolicyNet for all six relations (Table 2b, per-relation learning curves, one
                 rollout video per relation);
6. ``report``    ``OUT/report/index.html``: tables beside the paper's, figures, rollout videos,
                 commands, seeds, versions and each stage's wall time.

``--quick`` (the default) uses smaller budgets so that the run fits in about 15 minutes on 2 cores;
the report says which. ``--full`` uses the paper's budgets.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from narrated.errors import ConfigError, check_fields, validate_on_init
from narrated.policy.envs.tasks import RELATION_WEIGHTS as TABLE2B_WEIGHTS

STAGES = ("data", "rewards", "figures", "policies", "relations", "report")
#: One instruction per relation, shown carried out in the report by the six-relation policy (seen objects).
RELATION_INSTRUCTIONS = ("put the duck inside the red box", "set the cube down on top of the book",
                         "place the lego behind the blue bowl", "put the mug in front of the green box",
                         "put the ball to the left of the tray", "move the orange to the right of the book")
#: Relation sampling weights of the six-relation runs (in, on, then the directional ones), as Table 2b's.
RELATION_WEIGHTS = list(TABLE2B_WEIGHTS)
#: Instructions the trained policy is shown carrying out in the report (the last two name unseen objects).
INSTRUCTIONS = ("put the duck inside the red box", "place the lego in the blue bowl",
                "put the teddy bear into the purple basket", "drop the can inside the box")


@dataclass(frozen=True)
class Config:
    """Reproduce the paper end to end and write an HTML report."""

    out: Path = Path("outputs/reproduce")
    """Folder for the stages' outputs (OUT/stages/...), shared caches (OUT/cache) and the report (OUT/report)."""
    quick: bool = True
    """Small budgets (about 15 minutes on 2 cores); the report states them. The default."""
    full: bool = False
    """The paper's budgets (3 seeds, 14 videos, full training); overrides --quick."""
    force: tuple[str, ...] = ()
    """Stages to redo even if cached: data, rewards, figures, policies, report."""
    seed: int = 0
    """Base seed of every stage."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)
        unknown = [name for name in self.force if name not in STAGES]
        if unknown:
            raise ConfigError(f"--force names unknown stage(s) {', '.join(unknown)}; stages are {', '.join(STAGES)}")


def budgets(full: bool) -> dict[str, dict[str, Any]]:
    """The parameters of each stage, for --quick or --full."""
    if full:
        return {
            "data": {"videos": 14, "seeds": 3, "image_size": 128},
            "rewards": {"seeds": 3, "videos": 14, "images": 2000, "per_relation": 100, "pretrain_epochs": 30,
                        "finetune_epochs": 15, "sweep": [0.0, 0.25, 0.5, 0.75, 1.0]},
            "figures": {},
            "policies": {"obs": ["object", "rgb"], "rewards": ["oracle", "learned"], "seeds": [0, 1, 2],
                         "timesteps": {"object": 8000, "rgb": 3000}, "rgb_batch_size": 64, "rgb_augment_shift": 4,
                         "test_episodes": 200,
                         "workers": 2, "curve_every": 1000,
                         "curve_episodes": 50, "ablation": True, "instructions": INSTRUCTIONS},
            "relations": {"rewards": ["oracle", "learned"], "seeds": [0, 1, 2], "timesteps": 30000,
                          "relation_weights": RELATION_WEIGHTS,
                          "specialist_timesteps": 8000, "specialist": True, "test_episodes": 200, "workers": 2,
                          "curve_every": 8000, "curve_episodes": 30, "instructions": RELATION_INSTRUCTIONS},
            "report": {},
        }
    return {
        "data": {"videos": 14, "seeds": 1, "image_size": 128},
        "rewards": {"seeds": 1, "videos": 14, "images": 1000, "per_relation": 100, "pretrain_epochs": 30,
                    "finetune_epochs": 15, "sweep": [0.0, 1.0]},
        "figures": {},
        "policies": {"obs": ["object", "rgb"], "rewards": ["oracle", "learned"], "seeds": [0],
                     "timesteps": {"object": 3000, "rgb": 1500}, "rgb_batch_size": 64, "rgb_augment_shift": 4,
                     "test_episodes": 100,
                     "workers": 2, "curve_every": 1000,
                     "curve_episodes": 30, "ablation": True, "instructions": INSTRUCTIONS},
        "relations": {"rewards": ["learned"], "seeds": [0], "timesteps": 8000, "relation_weights": RELATION_WEIGHTS,
                      "specialist_timesteps": 3000,
                      "specialist": False, "test_episodes": 50, "workers": 1, "curve_every": 4000,
                      "curve_episodes": 10, "instructions": RELATION_INSTRUCTIONS},
        "report": {},
    }


def run(config: Config) -> None:
    """Run (or resume) the pipeline with a progress display, then print where the report is."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from narrated import __version__
    from narrated.report.stages import run_pipeline

    console = Console()
    stages = build_stages(config)
    with Progress(
        TextColumn("[bold]{task.fields[stage]:<9}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TextColumn("· about {task.fields[left]} left in all"),
        console=console,
    ) as progress:
        tasks = {s.name: progress.add_task(s.name, total=1.0, stage=s.name, left="?") for s in stages}

        def on_progress(name: str, fraction: float, left: float) -> None:
            progress.update(tasks[name], completed=fraction)
            for task in tasks.values():
                progress.update(task, left=_duration(left))

        # The report is cheap and lives outside its stage folder: always rewrite it.
        force = tuple(dict.fromkeys((*config.force, "report")))
        results = run_pipeline(stages, Path(config.out) / "stages", force=force, on_progress=on_progress,
                               version=__version__, anchor=Path(config.out))
    for name, result in results.items():
        state = "cached" if result.cached else "ran"
        console.print(f"{name:<9} {state:>6}  {result.wall_s:7.1f} s")
    console.print(f"[bold green]report:[/] {results['report'].results['index']}")


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s"


def build_stages(config: Config):
    """The pipeline's stages for this configuration."""
    from narrated.report.stages import Stage

    params = budgets(config.full)
    shared = {"seed": config.seed, "cache": str(Path(config.out) / "cache"), "mode": "full" if config.full else "quick"}
    estimates = {"data": 150, "rewards": 240, "figures": 40, "policies": 300, "relations": 240, "report": 5}
    if config.full:
        estimates = {k: v * 4 for k, v in estimates.items()}
    runners = {"data": _data, "rewards": _rewards, "figures": _figures, "policies": _policies,
               "relations": _relations, "report": _report}
    depends = {"data": (), "rewards": ("data",), "figures": ("rewards",), "policies": ("rewards",),
               "relations": ("rewards",), "report": ("data", "rewards", "figures", "policies", "relations")}
    return [Stage(name, runners[name], {**params[name], **shared}, depends[name], estimates[name], ("cache",))
            for name in STAGES]


# ---------------------------------------------------------------------------------------------- stages


def _data(ctx) -> dict[str, Any]:
    """Generate the demonstration videos of every reward seed (into the shared cache)."""
    from narrated.demos.format import NVDDataset
    from narrated.reward.benchmark import demonstration_dataset

    params = ctx.params
    datasets, counts = [], {"videos": 0, "demonstrations": 0, "success": 0}
    for index in range(params["seeds"]):
        path = demonstration_dataset(Path(params["cache"]), params["videos"], params["seed"] + index, progress=False)
        data = NVDDataset(path)
        demos = [d for e in data.episodes for d in e["gt_demos"]]
        counts["videos"] += len(data)
        counts["demonstrations"] += len(demos)
        counts["success"] += sum(d["success"] for d in demos)
        datasets.append(str(path))
        ctx.advance((index + 1) / params["seeds"])
    example = NVDDataset(datasets[0])
    first = example.video_ids[0]
    return {"datasets": datasets, **counts, "example_video": str(example.video_path(first)),
            "example_narration": [c.text for c in example.narration(first)[:6]]}


def _reward_config(params: dict[str, Any], out: Path):
    from narrated.reward.benchmark import Config as BenchmarkConfig

    return BenchmarkConfig(
        out=out, cache=Path(params["cache"]), seeds=params["seeds"], videos=params["videos"], images=params["images"],
        sweep=tuple(params["sweep"]), per_relation=params["per_relation"], pretrain_epochs=params["pretrain_epochs"],
        finetune_epochs=params["finetune_epochs"], figures=False, progress=False,
    )


def _rewards(ctx) -> dict[str, Any]:
    """Train Pretrained / RandomNeg / HardNeg / HardNeg-scratch per seed and measure Table 1."""
    from narrated.reward.benchmark import bias_sweep, run_seed, summarise
    from narrated.reward.report import write_outputs

    config = _reward_config(ctx.params, ctx.folder)
    began = time.perf_counter()
    per_seed = []
    steps = config.seeds + 1
    for seed in range(config.seeds):
        per_seed.append(run_seed(config, ctx.params["seed"] + seed))
        ctx.advance((seed + 1) / steps)
    sweep = bias_sweep(config) if config.sweep else []
    rows = summarise(per_seed)
    write_outputs(ctx.folder, rows, sweep, config, time.perf_counter() - began)
    first = ctx.folder / f"seed{ctx.params['seed']}"
    return {
        "rows": rows,
        "sweep": sweep,
        "table_csv": str(ctx.folder / "table.csv"),
        "table_png": str(ctx.folder / "table1.png"),
        "pretrained": str(first / "pretrained"),
        "hardneg": str(first / "hardneg"),
    }


def _figures(ctx) -> dict[str, Any]:
    from narrated.reward.figures import draw_all

    rewards = ctx.inputs["rewards"]
    paths = draw_all(Path(rewards["pretrained"]), Path(rewards["hardneg"]), ctx.folder, cache=Path(ctx.params["cache"]))
    return {"figures": [str(p) for p in paths]}


def _policies(ctx) -> dict[str, Any]:
    """Train each (network, reward) policy, evaluate it on seen and unseen objects, record a few rollouts."""
    import multiprocessing

    import numpy as np
    import torch

    from narrated.policy.benchmark import NET_NAMES, PAPER, REWARD_NAMES, _plot
    from narrated.policy.instruct import Config as InstructConfig
    from narrated.policy.instruct import instruct
    from narrated.policy.train import Config as TrainConfig
    from narrated.reward.detector import RewardDetector

    torch.set_num_threads(1)
    params = ctx.params
    detector_path = ctx.inputs["rewards"]["hardneg"]
    jobs = [(obs, reward, True) for obs in params["obs"] for reward in params["rewards"]]
    if params["ablation"]:
        jobs.append(("object", "oracle", False))
    work = []
    for obs, reward, shaped in jobs:
        for seed in params["seeds"]:
            # RGB at the paper's batch of 512 costs ~2.5 s per gradient step on a CPU: batch 64 (stated).
            # Replayed images shifted by up to 4 px (DrQ-style), as Table 2's RGB rows (docs/policy.md).
            batch = ({"batch_size": params["rgb_batch_size"], "augment_shift": params["rgb_augment_shift"]}
                     if obs == "rgb" else {})
            config = TrainConfig(obs=obs, reward=reward, shaped=shaped, seed=params["seed"] + seed, **batch,
                                 timesteps=params["timesteps"][obs], eval_every=params["curve_every"],
                                 eval_episodes=params["curve_episodes"], output=ctx.folder / "policies",
                                 runs_dir=ctx.folder / "runs", progress=False, checkpoint_every=0)
            work.append((config, detector_path, params["test_episodes"], seed))
    work.sort(key=lambda item: item[0].obs != "rgb")  # the long RGB runs first, so the workers finish together
    runs, curves, policies = [], {}, {}
    context = multiprocessing.get_context("spawn")
    with context.Pool(params["workers"], maxtasksperchild=1) as pool:
        for run in pool.imap_unordered(_policy_job, work):
            key = (run["obs"], run["reward"], run["shaped"])
            curves.setdefault(key, []).append(run.pop("curve"))
            policies.setdefault(key, {})[run["seed"]] = run.pop("policy_dir")
            runs.append(run)
            ctx.advance(len(runs) / (len(work) + 1))
    runs.sort(key=lambda r: (r["obs"], r["reward"], not r["shaped"], r["seed"]))
    detector = RewardDetector.load(detector_path)
    images = []
    if params["curve_every"]:
        _plot(curves, ctx.folder / "learning_curves.png")
        images.append([str(ctx.folder / "learning_curves.png"),
                       "Test success (seen objects) against training episodes"])
    rows = []
    for obs, reward, shaped in jobs:
        group = [r for r in runs if (r["obs"], r["reward"], r["shaped"]) == (obs, reward, shaped)]
        cells = []
        for split in ("seen", "unseen"):
            values = np.array([r[split] for r in group])
            cells.append(f"{values.mean():.3f} ± {(values.max() - values.min()) / 2:.3f}")
        paper = PAPER[(obs, reward)] if shaped else ("", "")
        name = f"{NET_NAMES[obs]}({REWARD_NAMES[reward]}{'' if shaped else ', binary only'})"
        rows.append([name, *cells, *paper, len(group)])
    videos = []
    by_seed = policies.get(("object", "learned", True)) or next(iter(policies.values()))
    best = by_seed[min(by_seed)]
    for index, sentence in enumerate(params["instructions"]):
        path = ctx.folder / f"rollout_{index}.mp4"
        outcome = instruct(InstructConfig(sentence=sentence, policy=Path(best), video=path, seed=index),
                           scorer=detector)
        videos.append([str(path), f"\"{sentence}\": success by the rule {outcome['success']}, "
                                  f"reward detector says {outcome['detector']}"])
    ctx.advance(1.0)
    header = ["policy", "seen", "unseen", "paper seen", "paper unseen", "seeds"]
    notes = []
    if params["mode"] == "quick":
        notes.append(f"Quick budget: {params['timesteps']['object']} action selections per ObjectPolicyNet run and "
                     f"{params['timesteps']['rgb']} per RGBPolicyNet run, {len(params['seeds'])} seed(s), "
                     f"{params['test_episodes']} test episodes per split (the full run uses more).")
    notes.append(f"RGBPolicyNet trains with batch {params['rgb_batch_size']}, not the paper's 512: one 512-image "
                 "gradient step takes about 2.5 s on this CPU; its replayed images are shifted by up to "
                 f"{params['rgb_augment_shift']} px (DrQ-style augmentation, not in the paper).")
    return {"runs": runs, "notes": notes, "images": images, "videos": videos,
            "tables": [{"header": header, "rows": rows, "caption": "Success rate by the ground-truth rule "
                        "(mean ± half the range over seeds), beside the paper's Table 2"}]}


def _policy_job(item) -> dict[str, Any]:
    """Train and evaluate one policy run (in a worker process); its results and learning curve."""
    import torch

    from narrated.policy.checkpoint import load_policy
    from narrated.policy.envs.place import PlaceObjectEnv
    from narrated.policy.evaluate import evaluate
    from narrated.policy.train import train
    from narrated.reward.detector import RewardDetector

    config, detector_path, test_episodes, seed = item
    torch.set_num_threads(1)
    scorer = RewardDetector.load(detector_path) if config.reward == "learned" else None
    result = train(config, scorer=scorer)
    policy = load_policy(result.policy_dir)
    success = {}
    for split in ("seen", "unseen"):
        env = PlaceObjectEnv(obs_mode=config.obs, split=split)
        success[split] = evaluate(policy.act, env, test_episodes)
        env.close()
    return {"obs": config.obs, "reward": config.reward, "shaped": config.shaped, "seed": seed, **success,
            "train_s": result.wall_s, "curve": result.curve, "policy_dir": str(result.policy_dir)}


def _relations(ctx) -> dict[str, Any]:
    """Table 2b: the six-relation ObjectPolicyNet per reward and seed, per relation; one rollout video each."""
    from narrated.policy.instruct import Config as InstructConfig
    from narrated.policy.instruct import instruct
    from narrated.policy.table2b import TABLE_HEADER, run_table, table_rows
    from narrated.reward.detector import RewardDetector

    params = ctx.params
    detector_path = ctx.inputs["rewards"]["hardneg"]
    runs = run_table(params["rewards"], [params["seed"] + s for s in params["seeds"]], params["timesteps"],
                     params["specialist_timesteps"], ctx.folder, params["test_episodes"], params["curve_every"],
                     params["curve_episodes"], params["workers"], specialist=params["specialist"],
                     on_run=lambda fraction: ctx.advance(0.9 * fraction), detector=detector_path,
                     relation_weights=tuple(params["relation_weights"]))
    images = []
    if params["curve_every"]:  # run_table drew it
        images.append([str(ctx.folder / "learning_curves_relations.png"),
                       "Test success per relation (seen objects) against training episodes"])
    multi = [r for r in runs if r.policy == "multi"]
    chosen = min((r for r in multi if r.reward == "learned"), key=lambda r: r.seed, default=multi[0])
    detector, videos = RewardDetector.load(detector_path), []
    for index, sentence in enumerate(params["instructions"]):
        path = ctx.folder / f"relation_rollout_{index}.mp4"
        outcome = instruct(InstructConfig(sentence=sentence, policy=Path(chosen.policy_dir), video=path, seed=index),
                           scorer=detector)
        videos.append([str(path), f"\"{sentence}\": success by the rule {outcome['success']}, "
                                  f"reward detector says {outcome['detector']}"])
    notes = [f"{params['timesteps']} action selections per six-relation run, {len(params['seeds'])} seed(s), "
             f"{params['test_episodes']} test episodes per relation and split; R_d uses this run's HardNeg detector."]
    if params["mode"] == "quick":
        notes.append("Quick budget: far below Table 2b's (30000 selections, 3 seeds, 200 episodes, both rewards, the "
                     "'in' specialist beside it; see README); a pipeline check, not the measurement.")
    ctx.advance(1.0)
    return {"notes": notes, "images": images, "videos": videos,
            "tables": [{"header": TABLE_HEADER, "rows": table_rows(runs),
                        "caption": "Success rate by the ground-truth rule per relation (mean ± half the range "
                                   "over seeds)"}]}


def _report(ctx) -> dict[str, Any]:
    from narrated.report.summary import build_report

    index = build_report(ctx, report_folder=Path(ctx.params["cache"]).parent / "report")
    return {"index": str(index)}
