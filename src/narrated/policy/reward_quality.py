"""`narrated benchmark reward-quality`: a reward checkpoint measured as the field measures rewards today.

On held-out sets no training used (`narrated.seeds`; test seeds, or with ``--validation`` the validation
seeds where settings are chosen), per split and relation, for each checkpoint (several checkpoints are
training seeds: mean +- half range):

* progress alignment on held-out demonstrations (`narrated.reward.quality.alignment`): VOC of the decision
  margin (score - threshold) and of the progress head, Pearson r against the simulator's progress, and
  the VOC of that true progress (the ceiling on these demonstrations);
* counterfactual discrimination (`narrated.reward.quality.counterfactual`): preference accuracy of the
  true sentence over other relations / swapped roles / another object, and the 6 x 6 confusion diagonal;
* near-miss success detection (`narrated.reward.quality.near_miss`): precision, recall, F1 and the
  false-success rate of the binary reward on clear positives and subjects 1-6 cm outside the region;
* rollout ranking (`narrated.policy.ranking`): Kendall tau-b of the binary R_d return, the final
  margin and the dense return against the graded outcome, with the most a tie-free return can reach;
* Fig. 4 retrieval: top-5 precision on the paper's 75-image pool, every relation (seen assets).

Writes ``reward_quality.json`` (every value of every checkpoint), ``reward_quality.md`` (the table with
the published anchors, which were measured on other data) and, with ``--figures``, ``confusion.png`` and
``progress_curves.png``. Held-out sets are cached under ``--cache`` as JSON / npz (no pickle).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape

from narrated.atomic import atomic_path, write_json
from narrated.cachekeys import code_digest, settings_digest
from narrated.caches import read_cached
from narrated.config.benchmark_reward_quality import VALIDATION_SEED_SHIFT, Config
from narrated.errors import mask_secrets
from narrated.goals import RELATIONS
from narrated.policy.ranking import Rollout, collect_rollouts, rank_rollouts
from narrated.reward.detector import RewardDetector
from narrated.reward.quality.alignment import alignment
from narrated.reward.quality.counterfactual import counterfactuals
from narrated.reward.quality.demos import DemoTrack, held_out_tracks, tracks_from_json, tracks_to_json
from narrated.reward.quality.figures import draw_figures
from narrated.reward.quality.near_miss import NearMissSet, build_near_miss, retrieval_precision, success_detection
from narrated.reward.scenes import BoxExamples
from narrated.staging import fetch

#: Published figures of other reward models, on *their* data (the issue's anchors): (value, source).
ANCHORS: dict[str, str] = {
    "VOC (margin)": "GVL zero-shot 0.77-0.79 (xArm pick-and-place); ReWiND rho 0.79 (Meta-World, unseen tasks)",
    "VOC (progress)": "GVL zero-shot 0.77-0.79; ReWiND rho 0.79",
    "Pearson r (progress)": "ReWiND 0.83 (Meta-World, unseen tasks); Robometer 0.92-0.94",
    "Pearson r (margin)": "ReWiND 0.83; Robometer 0.92-0.94",
    "preference (margin)": "Robometer 0.976 (different-task pairs); RL-VLM-F 0.65",
    "preference (progress)": "Robometer 0.976; RL-VLM-F 0.65",
    "near-miss precision": "GVL-SD one-shot 0.85",
    "near-miss recall": "GVL-SD one-shot 0.70",
    "Kendall tau (margin)": "Robometer 0.64",
    "Kendall tau (dense)": "Robometer 0.64",
}

#: The function that makes each held-out set: the code it reaches (`narrated.cachekeys.code_digest`) is part of
#: the set's cache name, so that editing it makes the set again.
SET_BUILDERS = {"demos": held_out_tracks, "near_miss": build_near_miss, "rollouts": collect_rollouts}


@dataclass
class HeldOut:
    """The held-out sets of one split."""

    split: str
    tracks: list[DemoTrack]
    near_miss: NearMissSet
    rollouts: list[Rollout]


def _seeds(config: Config) -> tuple[int, int]:
    """(near-miss seed, rollout seed) of the config's test or validation sets."""
    shift = VALIDATION_SEED_SHIFT if config.validation else 0
    return config.seed + shift, config.seed + shift


def _cache_file(config: Config, kind: str, split: str, count: int, suffix: str) -> Path:
    stem = f"quality_{kind}_{split}_{count}_seed{config.seed}{'_val' if config.validation else ''}"
    tag = settings_digest({"stem": stem, "source": code_digest(SET_BUILDERS[kind])})[:10]
    return Path(config.cache) / f"{stem}_{tag}.{suffix}"


def held_out(config: Config, split: str) -> HeldOut:
    """The held-out sets of `split` (read from ``--cache``, or built and written there)."""
    Path(config.cache).mkdir(parents=True, exist_ok=True)
    near_seed, rollout_seed = _seeds(config)
    # Each set is read back checked (narrated.caches.read_cached): a damaged file is built again with a note.
    tracks = read_cached(
        _cache_file(config, "demos", split, config.videos, "json"),
        lambda path: tracks_from_json(json.loads(path.read_text(encoding="utf-8"))),
        lambda: held_out_tracks(config.videos, config.seed, split, config.validation, progress_bar=config.progress),
        lambda path, built: write_json(path, tracks_to_json(built)))
    near = read_cached(
        _cache_file(config, "near_miss", split, config.per_relation, "npz"),
        lambda path: _load_near_miss(path, split, near_seed),
        lambda: build_near_miss(config.per_relation, near_seed, split, progress=config.progress), _save_near_miss)
    rollouts: list[Rollout] = []
    if config.rollouts > 0 and config.policy is not None:  # another policy's rollouts are not cached
        rollouts = collect_rollouts(config.rollouts, rollout_seed, split, policy=config.policy)
    elif config.rollouts > 0:
        rollouts = read_cached(
            _cache_file(config, "rollouts", split, config.rollouts, "json"),
            lambda path: [_rollout_from_json(r) for r in json.loads(path.read_text(encoding="utf-8"))],
            lambda: collect_rollouts(config.rollouts, rollout_seed, split, policy=None),
            lambda path, built: write_json(path, [asdict(r) for r in built]))
    return HeldOut(split, tracks, near, rollouts)


def _save_near_miss(path: Path, near: NearMissSet) -> None:
    near.examples.save(path)
    with atomic_path(path.with_suffix(".distances.npy")) as tmp, open(tmp, "wb") as handle:
        np.save(handle, near.distances)


def _load_near_miss(path: Path, split: str, seed: int) -> NearMissSet:
    return NearMissSet(BoxExamples.load(path), np.load(path.with_suffix(".distances.npy")), split, seed)


def _rollout_from_json(record: dict) -> Rollout:
    boxes = {key: tuple(None if b is None else tuple(b) for b in record[key]) for key in ("subject_boxes",
                                                                                          "object_boxes")}
    return Rollout(**(record | boxes | {"image_size": tuple(record["image_size"])}))


# ---------------------------------------------------------------------------------------------- measuring

Row = tuple[str, str, str]  # (metric, split, relation)


def _alignment_rows(detector: RewardDetector, sets: HeldOut) -> dict[Row, float]:
    found = alignment(detector, sets.tracks)
    rows: dict[Row, float] = {}
    for signal, metric in (("margin", "margin"), ("progress", "progress"), ("true progress", "true progress")):
        for relation, value in found.voc.get(signal, {}).items():
            rows[(f"VOC ({metric})", sets.split, relation)] = value
        if signal != "true progress":
            for relation, value in found.pearson.get(signal, {}).items():
                rows[(f"Pearson r ({metric})", sets.split, relation)] = value
    return rows


def _counterfactual_rows(detector: RewardDetector, sets: HeldOut, seed: int) -> dict[Row, float]:
    rows: dict[Row, float] = {}
    for signal in ("margin", "progress") if detector.has_progress else ("margin",):
        found = counterfactuals(detector, sets.tracks, signal, seed)
        for relation, value in found.preference.items():
            rows[(f"preference ({signal})", sets.split, relation)] = value
        for kind, value in found.by_kind.items():
            rows[(f"preference ({signal}), {kind}", sets.split, "all")] = value
        if signal == "margin":
            for index, relation in enumerate(RELATIONS):
                if found.confusion_counts[index]:
                    rows[("confusion diagonal", sets.split, relation)] = float(found.confusion[index, index])
            counts = found.confusion_counts
            if counts.sum():
                diagonal = np.nan_to_num(found.confusion.diagonal()) * counts
                rows[("confusion diagonal", sets.split, "all")] = float(diagonal.sum() / counts.sum())
    return rows


def _near_miss_rows(detector: RewardDetector, sets: HeldOut) -> dict[Row, float]:
    rows: dict[Row, float] = {}
    for relation, found in success_detection(detector, sets.near_miss).items():
        key = "all" if relation == "overall" else relation
        for metric, value in (("near-miss precision", found.precision), ("near-miss recall", found.recall),
                              ("near-miss F1", found.f1), ("false-success rate", found.false_success_rate)):
            rows[(metric, sets.split, key)] = float(value)
    return rows


def _ranking_rows(detector: RewardDetector, sets: HeldOut) -> dict[Row, float]:
    if not sets.rollouts:
        return {}
    result = rank_rollouts(detector, sets.rollouts)
    rows: dict[Row, float] = {}
    for row in result.rows:
        if row.split not in (sets.split, "all"):
            continue
        rows[("Kendall tau (binary)", sets.split, row.relation)] = row.binary.outcome
        rows[("Kendall tau (margin)", sets.split, row.relation)] = row.margin.outcome
        if row.dense is not None:
            rows[("Kendall tau (dense)", sets.split, row.relation)] = row.dense.outcome
        rows[("Kendall tau ceiling (tie-free return)", sets.split, row.relation)] = row.untied_ceiling.outcome
        rows[("Kendall tau ceiling (binary return)", sets.split, row.relation)] = row.binary_ceiling
    return rows


def measure_checkpoint(detector: RewardDetector, sets: list[HeldOut], seed: int = 0) -> dict[Row, float]:
    """Every metric of one checkpoint on the held-out sets: {(metric, split, relation): value}."""
    rows: dict[Row, float] = {}
    for split_sets in sets:
        rows |= _alignment_rows(detector, split_sets)
        rows |= _counterfactual_rows(detector, split_sets, seed)
        rows |= _near_miss_rows(detector, split_sets)
        rows |= _ranking_rows(detector, split_sets)
    retrieval = retrieval_precision(detector, seed=seed)
    for relation, value in retrieval.items():
        rows[("Fig. 4 top-5 precision", "seen", relation)] = value
    rows[("Fig. 4 top-5 precision", "seen", "all")] = float(np.mean(list(retrieval.values())))
    return rows


@dataclass(frozen=True)
class RewardQuality:
    """What `measure` measured.

    Attributes:
        checkpoints: the checkpoints, in the order of each row's values.
        rows: {(metric, split, relation): one value per checkpoint}.
        sets: {split: {"demonstrations": n, "near_miss": n, "rollouts": n}}.
        validation: measured on the validation sets (else the test sets).
        seconds: wall time.
    """

    checkpoints: tuple[str, ...]
    rows: dict[Row, tuple[float, ...]]
    sets: dict[str, dict[str, int]]
    validation: bool
    seconds: float

    def cell(self, metric: str, split: str, relation: str = "all") -> str:
        """``mean +- half range (n)`` of one row, or "-" where it was not measured."""
        values = [v for v in self.rows.get((metric, split, relation), ()) if np.isfinite(v)]
        if not values:
            return "-"
        if len(values) == 1:
            return f"{values[0]:.3f}"
        return f"{np.mean(values):.3f} ± {(max(values) - min(values)) / 2:.3f}"

    def metrics(self) -> list[str]:
        """The metric names, in the order they were measured."""
        return list(dict.fromkeys(metric for metric, _, _ in self.rows))


def measure(config: Config, sets: list[HeldOut] | None = None) -> RewardQuality:
    """Measure every checkpoint of the config on its held-out sets (built or read from the cache if None)."""
    began = time.perf_counter()
    sets = sets if sets is not None else [held_out(config, split) for split in config.splits]
    paths = config.checkpoints or (None,)
    values: dict[Row, list[float]] = {}
    for index, path in enumerate(paths):
        detector = RewardDetector.load(None if path is None else fetch(path, what="--checkpoints"))
        for row, value in measure_checkpoint(detector, sets, seed=_seeds(config)[0]).items():
            values.setdefault(row, [float("nan")] * index).append(value)
        for row in values:  # a row this checkpoint lacks (no progress head) stays NaN for it
            if len(values[row]) <= index:
                values[row].append(float("nan"))
    names = tuple(str(p) if p is not None else "shipped (src/narrated/reward/default)" for p in paths)
    counts = {s.split: {"demonstrations": len(s.tracks), "near_miss": len(s.near_miss), "rollouts": len(s.rollouts)}
              for s in sets}
    return RewardQuality(names, {row: tuple(v) for row, v in values.items()}, counts, config.validation,
                         time.perf_counter() - began)


# ---------------------------------------------------------------------------------------------- output

def table_rows(result: RewardQuality, splits: tuple[str, ...]) -> tuple[list[str], list[list[str]]]:
    """The results table as (header, rows): one row per metric and split, columns all + the six relations +
    the published anchor (other data); `markdown` prints it, `narrated reproduce` shows it."""
    header = ["metric", "split", "all", *RELATIONS, "published anchor (other data)"]
    rows = []
    for metric in result.metrics():
        for split in splits:
            if not any((metric, split, r) in result.rows for r in ("all", *RELATIONS)):
                continue
            cells = [result.cell(metric, split, relation) for relation in ("all", *RELATIONS)]
            rows.append([metric, split, *cells, ANCHORS.get(metric, "")])
    return header, rows


def markdown(result: RewardQuality, splits: tuple[str, ...]) -> str:
    """The results table (`table_rows`) as markdown, after a line that says what it was measured on."""
    header, rows = table_rows(result, splits)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    seeds = len(result.checkpoints)
    which = "validation" if result.validation else "test"
    intro = (f"Reward quality on the {which} sets, {seeds} checkpoint{'s' if seeds > 1 else ''} "
             f"({'mean ± half range over them' if seeds > 1 else 'one training seed'}): "
             + "; ".join(f"{split}: {c['demonstrations']} demonstrations, {c['near_miss']} near-miss rows, "
                         f"{c['rollouts']} rollouts" for split, c in result.sets.items())
             + ". Anchors are other models' published figures on other data.")
    return intro + "\n\n" + "\n".join(lines) + "\n"


def to_json(result: RewardQuality, config: Config) -> dict:
    """The JSON record of a run: settings, checkpoints and every value of every checkpoint."""
    return {
        "command": "narrated benchmark reward-quality",
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()},
        "checkpoints": list(result.checkpoints),
        "validation": result.validation,
        "sets": result.sets,
        "seconds": round(result.seconds, 1),
        "rows": [{"metric": m, "split": s, "relation": r, "values": [None if not np.isfinite(x) else x for x in v]}
                 for (m, s, r), v in result.rows.items()],
    }


def run(config: Config) -> RewardQuality:
    """Measure, print the table, write reward_quality.json / .md and the figures into --out."""
    sets = [held_out(config, split) for split in config.splits]
    result = measure(config, sets)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown(result, config.splits)
    write_json(out / "reward_quality.json", to_json(result, config))
    with atomic_path(out / "reward_quality.md") as tmp:
        tmp.write_text(table, encoding="utf-8")
    if config.figures:
        detector = RewardDetector.load(None if not config.checkpoints else fetch(config.checkpoints[0]))
        draw_figures(detector, {s.split: s.tracks for s in sets}, out, seed=_seeds(config)[0])
    print(table)  # plain: a markdown table that a terminal's width must not fold
    Console().print(f"[bold]{escape(mask_secrets(str(out)))}[/]: reward_quality.json, reward_quality.md"
                    f"{', confusion.png, progress_curves.png' if config.figures else ''} "
                    f"({result.seconds:.0f} s)")
    return result
