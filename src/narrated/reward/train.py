"""The training loop shared by pretraining and fine-tuning: a contrastive hinge over (positive,
negative) pairs of one sentence, plus the threshold head's cross-entropy, with resumable state.

Loss of a pair (paper section 3.2, with the sign that makes positives win):
``max(0, margin - S(v_s, f_s^+, f_o^+) + S(v_s, f_s^-, f_o^-))``. The threshold head sees the score
detached, ``p(reward) = sigmoid(S - t(v_s))``, and is trained with binary cross-entropy (positives 1,
negatives 0), so it learns where to cut the score without bending the score itself.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from narrated.progressbar import bar
from narrated.reward.features import spatial_features
from narrated.reward.scenes import BoxExamples
from narrated.threads import close_quietly


@dataclass
class PairSet:
    """Training pairs: each a sentence, a positive configuration and a negative one.

    Attributes:
        sentences: the unique sentences.
        sentence_index: (P,) index into `sentences` of each pair.
        positive: (P, 2F) features [subject, object] of the positive configuration.
        negative: (P, 2F) features of the negative configuration.
        negative_sentence_index: (P,) index into `sentences` of the sentence the negative is scored with, where
            it is another one (a counterfactual sentence of the same frame,
            `narrated.reward.pairs.sentence_negative_pairs`); None: every negative under its pair's sentence.
    """

    sentences: list[str]
    sentence_index: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    negative_sentence_index: np.ndarray | None = None

    def negative_sentences(self) -> np.ndarray:
        """(P,) index of the sentence each negative is scored with."""
        return self.sentence_index if self.negative_sentence_index is None else self.negative_sentence_index

    def __len__(self) -> int:
        return len(self.sentence_index)


def example_features(examples: BoxExamples, with_size: bool) -> np.ndarray:
    """(N, 2F) float32 features ``[f_subject, f_object]`` of every row."""
    if len(examples) == 0:
        return np.zeros((0, 2 * (7 if with_size else 5)), dtype=np.float32)
    subject = spatial_features(examples.subject_boxes, examples.image_size, with_size)
    obj = spatial_features(examples.object_boxes, examples.image_size, with_size)
    return np.concatenate([subject, obj], axis=1)


@dataclass(frozen=True)
class TrainSettings:
    """Optimisation settings.

    Attributes:
        epochs: passes over the pairs.
        batch_size: pairs per step.
        lr: Adam learning rate.
        margin: hinge margin.
        weight_decay: Adam weight decay.
        seed: seed of shuffling, negative sampling and initialisation.
        score_bce: weight of a cross-entropy that also trains the *score* against the (detached)
            threshold: ``BCE(sigmoid(S - t.detach()))``. The hinge only ranks a positive above its own
            negatives; this pushes every negative under the sentence's threshold. 0: off.
    """

    epochs: int = 30
    batch_size: int = 64
    lr: float = 3e-3
    margin: float = 1.0
    weight_decay: float = 1e-5
    seed: int = 0
    score_bce: float = 0.0


def pair_loss(model, vocab, pairs: PairSet, index: np.ndarray, margin: float,
              score_bce: float = 0.0) -> tuple[torch.Tensor, dict]:
    """Hinge + threshold cross-entropy of the pairs at `index`; returns (loss, metrics).

    A pair whose negative is scored with another sentence (`PairSet.negative_sentence_index`) compares the
    two sentences' scores of one frame, and each side's threshold is its own sentence's.
    """
    crossed = pairs.negative_sentence_index is not None
    wanted = np.concatenate([pairs.sentence_index[index], pairs.negative_sentences()[index]]) if crossed \
        else pairs.sentence_index[index]
    unique, inverse = np.unique(wanted, return_inverse=True)
    ids, lengths = vocab.encode([pairs.sentences[i] for i in unique])
    relation, _ = model.encode(torch.from_numpy(ids), torch.from_numpy(lengths))
    relation = relation[torch.from_numpy(inverse.reshape(-1))]
    relation, negative_relation = (relation[: len(index)], relation[len(index):]) if crossed else (relation, relation)
    half = pairs.positive.shape[1] // 2
    positive = torch.from_numpy(pairs.positive[index])
    negative = torch.from_numpy(pairs.negative[index])
    s_pos = model.score_embedded(relation, positive[:, :half], positive[:, half:])
    s_neg = model.score_embedded(negative_relation, negative[:, :half], negative[:, half:])
    hinge = F.relu(margin - s_pos + s_neg).mean()
    threshold = model.threshold(relation)
    negative_threshold = model.threshold(negative_relation) if crossed else threshold
    logits = torch.cat([s_pos.detach() - threshold, s_neg.detach() - negative_threshold])
    targets = torch.cat([torch.ones_like(s_pos), torch.zeros_like(s_neg)])
    bce = F.binary_cross_entropy_with_logits(logits, targets)
    ranked = (s_pos > s_neg).float().mean().item()
    if score_bce > 0:
        scored = torch.cat([s_pos - threshold.detach(), s_neg - negative_threshold.detach()])
        bce = bce + score_bce * F.binary_cross_entropy_with_logits(scored, targets)
    return hinge + bce, {"hinge": hinge.item(), "threshold_bce": bce.item(), "pair_accuracy": ranked}


def train(
    model,
    vocab,
    sample_pairs: Callable[[np.random.Generator], PairSet],
    settings: TrainSettings,
    run_dir: Path | None = None,
    resume_from: Path | None = None,
    progress: bool = True,
    on_epoch: Callable[[int, dict], None] | None = None,
) -> list[dict[str, float]]:
    """Train `model` in place; returns one metrics dict per epoch.

    Args:
        model: the relation module.
        vocab: its vocabulary.
        sample_pairs: draws an epoch's pairs (fixed hard negatives ignore the generator).
        settings: optimisation settings.
        run_dir: TensorBoard log folder (None: no logs).
        resume_from: a checkpoint folder with ``trainer.*`` state to continue from.
        progress: show a progress bar over epochs.
        on_epoch: called after each epoch with (epoch number, metrics) -- e.g. to checkpoint.
    """
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    optimizer = torch.optim.Adam(model.relation_parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    history: list[dict[str, float]] = []
    start = 0
    if resume_from is not None and (Path(resume_from) / "trainer.json").is_file():
        start, history, rng = load_trainer_state(Path(resume_from), optimizer)
    writer = _writer(run_dir, settings)
    try:
        model.train()
        for epoch in bar(range(start, settings.epochs), desc="epochs", disable=not progress, initial=start,
                         total=settings.epochs):
            pairs = sample_pairs(rng)
            order = rng.permutation(len(pairs))
            totals: dict[str, float] = {}
            began = time.perf_counter()
            for first in range(0, len(order), settings.batch_size):
                batch = order[first : first + settings.batch_size]
                loss, metrics = pair_loss(model, vocab, pairs, batch, settings.margin, settings.score_bce)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                for key, value in metrics.items():
                    totals[key] = totals.get(key, 0.0) + value
            steps = max(1, -(-len(order) // settings.batch_size))
            metrics = {key: value / steps for key, value in totals.items()} | {"seconds": time.perf_counter() - began}
            history.append(metrics)
            if writer is not None:
                for key, value in metrics.items():
                    writer.add_scalar(f"train/{key}", value, epoch + 1)
            if on_epoch is not None:
                on_epoch(epoch + 1, {"optimizer": optimizer, "history": history, "rng": rng})
    except BaseException:  # its thread is stopped, not left writing; a second disk-full error gives way
        close_quietly(writer)
        raise
    if writer is not None:
        writer.close()
    model.eval()
    return history


def _writer(run_dir: Path | None, settings: TrainSettings):
    if run_dir is None:
        return None
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run_dir))
    writer.add_text("hyperparameters", json.dumps(settings.__dict__, indent=1))
    return writer


def save_trainer_state(folder: Path, epoch: int, optimizer, history: list[dict], rng: np.random.Generator) -> None:
    """Write the optimizer moments, epoch, history and RNG state beside a checkpoint (for `--resume`)."""
    from safetensors.torch import save_file

    from narrated.atomic import atomic_path, write_json

    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for param_id, state in optimizer.state_dict()["state"].items():
        for key, value in state.items():
            name = f"{param_id}.{key}"
            if torch.is_tensor(value):
                tensors[name] = value.detach().cpu().contiguous().reshape(value.shape)
            else:
                scalars[name] = value
    tensors["torch_rng"] = torch.get_rng_state()
    with atomic_path(folder / "trainer.safetensors") as tmp:
        save_file(tensors, str(tmp))
    write_json(folder / "trainer.json", {
        "epoch": epoch,
        "history": history,
        "numpy_rng": rng.bit_generator.state,
        "param_groups": optimizer.state_dict()["param_groups"],
        "scalars": scalars,
    })


def load_trainer_state(folder: Path, optimizer) -> tuple[int, list[dict], np.random.Generator]:
    """Restore what `save_trainer_state` wrote; returns (epoch done, history, numpy generator)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from narrated.reward.checkpoint import CheckpointError

    try:
        record = json.loads((folder / "trainer.json").read_text(encoding="utf-8"))
        tensors = load_file(str(folder / "trainer.safetensors"))
        torch.set_rng_state(tensors.pop("torch_rng"))
        state: dict[int, dict[str, Any]] = {}
        for name, value in [*tensors.items(), *record["scalars"].items()]:
            param_id, key = name.split(".", 1)
            state.setdefault(int(param_id), {})[key] = value
        optimizer.load_state_dict({"state": state, "param_groups": record["param_groups"]})
        rng = np.random.default_rng()
        rng.bit_generator.state = record["numpy_rng"]
        return int(record["epoch"]), list(record["history"]), rng
    except (ValueError, TypeError, KeyError, AttributeError, RuntimeError, SafetensorError, FileNotFoundError) as error:
        detail = " ".join(f"{type(error).__name__}: {error}".split())[:200]
        raise CheckpointError(f"{folder}: the trainer state (trainer.json, trainer.safetensors) cannot be resumed "
                              f"({detail}); delete trainer.json to train from the start") from error
