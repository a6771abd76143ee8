"""`narrated pretrain`: train the relation module on a static captioned-image set (random negatives).

The stand-in for the paper's Visual Genome pretraining: by default the simulator-rendered static set
of `narrated.reward.static` with its photographic biases (``--bias``); with ``--visual-genome DIR`` a
real Visual Genome folder instead (`narrated.reward.visual_genome`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import torch
from rich.console import Console
from rich.markup import escape

from narrated.config.pretrain import Config
from narrated.config.relation_training import RelationShape, flat_record
from narrated.language.relations import SUPPORTED_PHRASES
from narrated.language.tokenize import tokenize
from narrated.reward.checkpoint import load_checkpoint, save_checkpoint
from narrated.reward.model import ModelConfig, RelationModule
from narrated.reward.pairs import random_negative_sampler
from narrated.reward.static import BiasModel, build_static_set
from narrated.reward.train import TrainSettings, save_trainer_state, train
from narrated.reward.visual_genome import load_visual_genome
from narrated.reward.vocab import Vocabulary
from narrated.reward.word_vectors import WORD_VECTOR_SIZE, word_vectors
from narrated.sim.assets import COLORS, catalogue
from narrated.staging import fetch, staged

__all__ = ["Config", "epoch_checkpointer", "extra_words", "pretrain", "run", "run_folder", "static_examples"]


def extra_words() -> list[str]:
    """Words every vocabulary knows: catalogue names and synonyms, colours, relation phrases."""
    words = {w for spec in catalogue() for name in spec.names for w in tokenize(name)}
    words |= set(COLORS) | {w for phrase in SUPPORTED_PHRASES for w in tokenize(phrase)}
    return sorted(words)


def static_examples(config: Config):
    """The static set the config asks for (rendered, or read from Visual Genome)."""
    if config.visual_genome is not None:
        return load_visual_genome(config.visual_genome)
    return build_static_set(config.images, config.seed, BiasModel.from_strength(config.bias),
                            progress=config.progress)


def fresh_module(shape: RelationShape, vocab: Vocabulary) -> RelationModule:
    """A newly initialised relation module of `shape` for `vocab` (its word vectors filled, if it has them)."""
    model = RelationModule(ModelConfig(len(vocab), shape.embed_dim, shape.hidden, with_size=shape.with_size,
                                       relative=shape.relative, containment=shape.containment,
                                       word_vectors=WORD_VECTOR_SIZE if shape.word_vectors else 0))
    if shape.word_vectors:
        model.set_word_vectors(torch.from_numpy(word_vectors(vocab.words)))
    return model


def pretrain(config: Config, static=None):
    """Train a fresh relation module on a static set; returns (model, vocab, static set, history)."""
    static = static if static is not None else static_examples(config)
    if len(static) < 2:
        raise ValueError("pretraining needs at least two static images")
    vocab = Vocabulary.build(static.sentences, extra=extra_words())
    torch.manual_seed(config.seed)
    shape = config.model
    model = fresh_module(shape, vocab)
    resume = config.out if config.resume else None
    if resume is not None and (config.out / "config.json").is_file():
        model, vocab, _ = load_checkpoint(config.out)
    training = config.train
    settings = TrainSettings(training.epochs, training.batch_size, config.learning_rate(), training.margin,
                             seed=config.seed)
    sampler = random_negative_sampler(static, static, shape.with_size)
    logs = run_folder(config.runs, "pretrain", config.out, config.seed)
    history = train(model, vocab, sampler, settings, run_dir=logs, resume_from=resume, progress=config.progress,
                    on_epoch=epoch_checkpointer(config.out, model, vocab, "pretrain", flat_record(config)))
    return model, vocab, static, history


def run_folder(runs: Path | None, command: str, out: Path, seed: int) -> Path | None:
    """The TensorBoard log folder of a run, ``runs/<command>__<out's name>__<seed>__<time>`` (None: no logs)."""
    if runs is None:
        return None
    return Path(runs) / f"{command}__{Path(out).name}__{seed}__{int(time.time())}"


def epoch_checkpointer(out: Path, model, vocab, command: str, config: dict):
    """An ``on_epoch`` callback of `narrated.reward.train.train` that saves the checkpoint and the trainer
    state after every epoch (so `--resume` continues); `config` is the JSON-able record of the run."""
    record = {"command": command, "config": config}

    def save(epoch: int, state: dict) -> None:
        model.eval()
        # The trainer state goes into the checkpoint's own commit: a kill never pairs epoch N's weights
        # with epoch N-1's optimizer (a resumed run then equals an uninterrupted one).
        save_checkpoint(out, model, vocab, record | {"epochs_done": epoch, "history": state["history"]},
                        extra=lambda staging: save_trainer_state(staging, epoch, state["optimizer"],
                                                                 state["history"], state["rng"]))
        model.train()

    return save


def run(config: Config) -> None:
    """Pretrain, save the checkpoint (and the static set as static.npz), print a summary; store URLs are
    read and written through local copies."""
    with staged(config.out) as out:
        _run(replace(config, visual_genome=fetch(config.visual_genome, what="--visual-genome"), out=out))


def _run(config: Config) -> None:
    model, vocab, static, history = pretrain(config)
    static.save(config.out / "static.npz")
    last = history[-1] if history else {}
    Console().print(
        f"[bold]{escape(str(config.out))}[/]: pretrained on {len(static)} static images (bias {config.bias}); "
        f"final hinge {last.get('hinge', float('nan')):.3f}, "
        f"pair accuracy {last.get('pair_accuracy', float('nan')):.3f}"
    )
