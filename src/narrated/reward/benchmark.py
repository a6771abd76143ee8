"""`narrated benchmark rewards`: the paper's Table 1, measured, mean ± spread over seeds.

For each seed: render a biased static set and pretrain on it (Pretrained); generate `--videos`
narrated demonstration videos and fine-tune the pretrained module with hard negatives (HardNeg), with
random static negatives (RandomNeg), and with hard negatives from scratch (HardNeg-scratch); score the
benchmark images of seen and of unseen objects (`narrated.reward.evaluation`); the hand-written 2D box
rule (`narrated.reward.rule`) is the ceiling row. A sweep over the static set's bias strength reports
the pretrained module's accuracy at each. Writes ``table.csv``, ``bias_sweep.csv``, ``table1.png`` and
the figures (`narrated.reward.figures`) into `--out`; datasets are cached under `--cache`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from narrated.cachekeys import Entry, code_digest, settings_digest
from narrated.caches import note_redone, read_cached
from narrated.config.benchmark_rewards import Config
from narrated.demos.format import FORMAT_VERSION
from narrated.demos.generate import Config as GenerateConfig
from narrated.demos.generate import generate_dataset
from narrated.executors import Resources, make_executor
from narrated.reward.detector import RewardDetector
from narrated.reward.evaluation import BENCHMARK_VERSION, accuracy_by_relation, build_benchmark
from narrated.reward.figures import draw_all
from narrated.reward.finetune import Config as FinetuneConfig
from narrated.reward.finetune import finetune
from narrated.reward.pairs import demonstration_examples
from narrated.reward.pretrain import Config as PretrainConfig
from narrated.reward.pretrain import pretrain
from narrated.reward.report import print_tables, write_outputs
from narrated.reward.rule import rule_predictions
from narrated.reward.scenes import BoxExamples
from narrated.reward.static import BiasModel, build_static_set
from narrated.seeds import reward_benchmark_video_seed

ROWS = ("Pretrained", "RandomNeg", "HardNeg", "HardNeg-scratch", "Rule (2D boxes)")


#: The functions that make a generated dataset and the image sets (static and benchmark): the code they reach
#: (`narrated.cachekeys.code_digest`) is part of their cache names, so that editing it makes them again.
DATASET_BUILDERS: tuple[Entry, ...] = (generate_dataset,)
IMAGE_BUILDERS: tuple[Entry, ...] = (build_static_set, build_benchmark)


def cache_tag(settings, builders: tuple[Entry, ...]) -> str:
    """A short tag of the settings and of the code that makes a cached file: part of its name."""
    return settings_digest({"settings": settings, "source": code_digest(*builders)})[:10]


def image_file(cache: Path, stem: str) -> Path:
    """The cache file of an image set named `stem` (its settings) made by the current `IMAGE_BUILDERS`."""
    return Path(cache) / f"{stem}_{cache_tag(stem, IMAGE_BUILDERS)}.npz"


def cached_examples(path: Path, build):
    """The `BoxExamples` saved at `path`, or ``build()``'s, saved there first (also in place of a damaged file)."""
    return read_cached(path, BoxExamples.load, build, lambda target, examples: examples.save(target))


def demonstration_dataset(cache: Path, videos: int, seed: int, progress: bool, workers: int = 1) -> Path:
    """A generated training dataset of `videos` videos from seeds ``1000 * seed ...`` (cached), made by `workers`
    processes (not part of the tag: the videos are the same with any count, tests/demos/test_generate.py)."""
    config = GenerateConfig(out=Path("."), videos=videos, seed=reward_benchmark_video_seed(seed))
    tag = cache_tag({"generate": config, "format": FORMAT_VERSION}, DATASET_BUILDERS)
    out = Path(cache) / f"nvd_seen_{videos}v_seed{seed}_{tag}"
    # Also when it is there: generate checks what it would skip and makes a damaged video again.
    note_redone(out, generate_dataset(replace(config, out=out, workers=max(1, min(workers, videos))),
                                      progress=progress))
    return out


def run_seed(config: Config, seed: int) -> dict:
    """Train every row of one seed; returns {row: {split: {relation: accuracy}}}."""
    folder = Path(config.out) / f"seed{seed}"
    cache = Path(config.cache)
    cache.mkdir(parents=True, exist_ok=True)
    static = cached_examples(image_file(cache, f"static_{config.images}_bias{config.bias}_seed{seed}"),
                              lambda: build_static_set(config.images, seed, BiasModel.from_strength(config.bias),
                                                       progress=config.progress))
    pre = PretrainConfig(out=folder / "pretrained", images=config.images, bias=config.bias, seed=seed,
                         train=replace(PretrainConfig.train, epochs=config.pretrain_epochs), runs=None,
                         progress=config.progress)
    pretrain(pre, static=static)
    static.save(pre.out / "static.npz")
    data = demonstration_dataset(cache, config.videos, seed, config.progress)
    demos = demonstration_examples(data, videos=config.videos)
    base = FinetuneConfig(data=data, init=pre.out, videos=config.videos, seed=seed,
                          train=replace(FinetuneConfig.train, epochs=config.finetune_epochs), runs=None,
                          progress=config.progress)
    variants = {
        "RandomNeg": replace(base, out=folder / "randomneg", negatives="random"),
        "HardNeg": replace(base, out=folder / "hardneg"),
        "HardNeg-scratch": replace(base, out=folder / "hardneg_scratch", init=None),
    }
    for variant in variants.values():
        finetune(variant, demos=demos, static=static)
    checkpoints = {"Pretrained": pre.out, **{name: v.out for name, v in variants.items()}}
    results: dict = {}
    for split in ("seen", "unseen"):
        name = f"benchmark_v{BENCHMARK_VERSION}_{split}_{config.per_relation}_seed{seed}"
        bench = cached_examples(image_file(cache, name),
                                 lambda split=split: build_benchmark(config.per_relation, seed, split,
                                                                     progress=config.progress))
        for name, path in checkpoints.items():
            scores, thresholds = RewardDetector.load(path).score_examples(bench)
            results.setdefault(name, {})[split] = accuracy_by_relation(scores > thresholds, bench)
        results.setdefault(ROWS[-1], {})[split] = accuracy_by_relation(rule_predictions(bench), bench)
    return results


def _seed_job(job: tuple[Config, int]) -> dict:
    return run_seed(*job)


def run_seeds(config: Config) -> list[dict]:
    """`run_seed` for seeds 0 .. --seeds - 1 through the --executor, one unit per seed; results in seed order."""
    jobs = [(config, seed) for seed in range(config.seeds)]
    results: dict[int, dict] = {}
    with make_executor(config.executor, config.workers, config.ray_address) as executor:
        for index, result in executor.map(_seed_job, jobs, Resources(cpus=1)):
            results[index] = result
    return [results[index] for index in range(len(jobs))]


def bias_sweep(config: Config) -> list[dict]:
    """Pretrained accuracy (seen benchmark) at each bias strength; one row per (strength, seed)."""
    rows = []
    cache = Path(config.cache)
    for seed in range(config.sweep_seeds):
        name = f"benchmark_v{BENCHMARK_VERSION}_seen_{config.per_relation}_seed{seed}"
        bench = cached_examples(image_file(cache, name),
                                 lambda seed=seed: build_benchmark(config.per_relation, seed, "seen"))
        for strength in config.sweep:
            static = cached_examples(image_file(cache, f"static_{config.images}_bias{strength}_seed{seed}"),
                                      lambda s=strength, seed=seed: build_static_set(
                                          config.images, seed, BiasModel.from_strength(s), progress=config.progress))
            out = Path(config.out) / "bias_sweep" / f"bias{strength}_seed{seed}"
            pretrain(PretrainConfig(out=out, bias=strength, seed=seed, runs=None, progress=config.progress,
                                    train=replace(PretrainConfig.train, epochs=config.pretrain_epochs)),
                     static=static)
            scores, thresholds = RewardDetector.load(out).score_examples(bench)
            rows.append({"bias": strength, "seed": seed, **accuracy_by_relation(scores > thresholds, bench)})
    return rows


def summarise(per_seed: list[dict]) -> list[dict]:
    """Long-format rows: model, split, relation, mean, std, per-seed values."""
    rows = []
    for name in ROWS:
        for split in ("seen", "unseen"):
            for relation in per_seed[0][name][split]:
                values = [seed[name][split][relation] for seed in per_seed]
                rows.append({"model": name, "split": split, "relation": relation, "mean": float(np.mean(values)),
                             "std": float(np.std(values)), "values": values})
    return rows


def run(config: Config) -> None:
    """Run the benchmark, print the tables, write CSV and PNG files."""
    began = time.perf_counter()
    Path(config.out).mkdir(parents=True, exist_ok=True)
    per_seed = run_seeds(config)
    sweep = bias_sweep(config) if config.sweep else []
    rows = summarise(per_seed)
    if config.figures:
        draw_all(Path(config.out) / "seed0" / "pretrained", Path(config.out) / "seed0" / "hardneg", Path(config.out),
                 cache=Path(config.cache))
    elapsed = time.perf_counter() - began
    write_outputs(Path(config.out), rows, sweep, config, elapsed)
    print_tables(rows, sweep, config, elapsed)
