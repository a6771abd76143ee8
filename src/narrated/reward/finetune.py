"""`narrated finetune`: fine-tune the relation module on narrated demonstrations.

``--negatives hard`` (HardNeg, the paper's method): each segment's last k frames against its first k
frames, same utterance, same two objects -- and, by default, against the last frames of other
demonstrations of the same two objects whose narrated relation excludes this one
(``--narrated-negatives``; 0 for the paper's recipe). ``--negatives random`` (RandomNeg, the baseline): the same
positives and loss, negatives drawn at random from the static set. Without ``--init`` the module is
trained from scratch (HardNeg-from-scratch).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import torch
from rich.console import Console
from rich.markup import escape

from narrated.config.finetune import Config
from narrated.config.relation_training import flat_record
from narrated.demos.format import DatasetError
from narrated.language.tokenize import tokenize
from narrated.reward.checkpoint import load_checkpoint, read_config, save_checkpoint
from narrated.reward.model import ModelConfig, RelationModule
from narrated.reward.pairs import (
    concatenate_pairs,
    demonstration_examples,
    fixed_sampler,
    hard_negative_pairs,
    mined_negative_sampler,
    narrated_negative_pairs,
    random_negative_sampler,
    sentence_negative_pairs,
    shifted_sampler,
)
from narrated.reward.pretrain import epoch_checkpointer, extra_words, fresh_module, run_folder
from narrated.reward.progress import ProgressSettings, progress_set, train_progress
from narrated.reward.scenes import BoxExamples
from narrated.reward.train import TrainSettings, train
from narrated.reward.vocab import Vocabulary
from narrated.reward.word_vectors import word_vectors
from narrated.seeds import NARRATED_NEGATIVES_OFFSET, PROGRESS_OFFSET, SENTENCE_NEGATIVES_OFFSET
from narrated.staging import fetch, staged

__all__ = ["Config", "finetune", "grow_vocabulary", "initial_model", "negative_sampler", "run"]


def grow_vocabulary(model, vocab, sentences: list[str]):
    """Add the words of `sentences` the vocabulary lacks; returns a model with a larger embedding."""
    added = vocab.add(sorted({w for s in sentences for w in tokenize(s)} - set(vocab.words)))
    if not added:
        return model
    config = ModelConfig(**(model.config.to_dict() | {"vocab_size": len(vocab)}))
    grown = RelationModule(config)
    state = model.state_dict()
    old = state["embedding.weight"]
    new = grown.embedding.weight.detach().clone()
    new[: old.shape[0]] = old
    state["embedding.weight"] = new
    if config.word_vectors:
        state["word_vectors"] = torch.cat([state["word_vectors"], torch.from_numpy(word_vectors(added))])
    grown.load_state_dict(state)
    with torch.no_grad():
        grown.embedding.weight[0].zero_()
    return grown


def initial_model(config: Config, sentences: list[str]):
    """The pretrained model (vocabulary grown by the demonstrations' words) or a fresh one."""
    # Seeded first: growing the vocabulary initialises the new words' embeddings.
    torch.manual_seed(config.seed)
    if config.resume and (config.out / "config.json").is_file():
        model, vocab, _ = load_checkpoint(config.out)
        return model.train(), vocab
    if config.init is not None:
        model, vocab, _ = load_checkpoint(config.init)
        if config.progress_only:  # new words would get new embeddings, and sentences with them new scores
            return model, vocab
        return grow_vocabulary(model, vocab, sentences).train(), vocab
    vocab = Vocabulary.build(sentences, extra=extra_words())
    return fresh_module(config.model, vocab), vocab


def negative_sampler(config: Config, demos, model, vocab, static=None):
    """The epoch sampler of (positive, negative) pairs that `config.negatives` asks for, boxes shifted.

    Args:
        config: the command's settings.
        demos: the `DemonstrationExamples` of `config.data`.
        model, vocab: the model being trained (mined negatives score with it).
        static: the static `BoxExamples` for random negatives (read from `Config.static_path` if None).
    """
    with_size = model.config.with_size
    if config.negatives == "hard":
        pairs = hard_negative_pairs(demos, with_size)
        if config.narrated_negatives > 0:
            pairs = concatenate_pairs(pairs, narrated_negative_pairs(demos, with_size, config.narrated_negatives,
                                                                     config.seed))
        for count, scope in ((config.reference_negatives, "reference"), (config.any_negatives, "any")):
            if count > 0:
                pairs = concatenate_pairs(pairs, narrated_negative_pairs(demos, with_size, count,
                                                                         config.seed + NARRATED_NEGATIVES_OFFSET,
                                                                         scope=scope))
        if config.sentence_negatives > 0:
            pairs = concatenate_pairs(pairs, sentence_negative_pairs(demos, with_size, config.sentence_negatives,
                                                                     config.seed + SENTENCE_NEGATIVES_OFFSET))
        sampler = fixed_sampler(pairs)
        if config.mined_negatives > 0:
            sampler = mined_negative_sampler(demos, with_size, model, vocab, pairs, config.mined_negatives,
                                             config.mined_scope)
    else:
        static = static if static is not None else BoxExamples.load(config.static_path())
        sampler = random_negative_sampler(demos.positives, static, with_size)
    return shifted_sampler(sampler, config.shift, config.shift)


def finetune(config: Config, demos=None, static=None):
    """Fine-tune as configured; returns (model, vocab, demonstration examples, history).

    Args:
        config: the command's settings.
        demos: already-read `DemonstrationExamples` of `config.data` (read if None).
        static: the static `BoxExamples` for random negatives (read if None and needed).
    """
    demos = demos if demos is not None else demonstration_examples(config.data, config.k, videos=config.videos,
                                                                    later_negatives=config.later_negatives)
    if demos.segments == 0:
        why = ", ".join(f"{n} {reason}" for reason, n in demos.skipped.items()) or "the narration has no utterances"
        raise DatasetError(f"{config.data}: no usable demonstration segments ({why}); check the narration and "
                           "the frames' boxes, or use more --videos")
    model, vocab = initial_model(config, demos.sentences)
    record = flat_record(config)
    if config.progress_only:  # the --init checkpoint's score and threshold, kept as they are
        fit_progress_head(config, model, vocab, record, [])
        return model.eval(), vocab, demos, []
    sampler = negative_sampler(config, demos, model, vocab, static)
    training = config.train
    settings = TrainSettings(training.epochs, training.batch_size, config.learning_rate(), training.margin,
                             seed=config.seed, score_bce=config.score_bce)
    logs = run_folder(config.runs, "finetune", config.out, config.seed)
    history = train(model, vocab, sampler, settings, run_dir=logs,
                    resume_from=config.out if config.resume else None, progress=config.progress,
                    on_epoch=epoch_checkpointer(config.out, model, vocab, "finetune", record))
    if config.progress_epochs > 0 and not _progress_done(config):
        fit_progress_head(config, model, vocab, record, history)
    return model, vocab, demos, history


def _progress_done(config: Config) -> bool:
    """Whether a resumed run's checkpoint already has its trained progress head."""
    if not config.resume or not (Path(config.out) / "config.json").is_file():
        return False
    record = read_config(config.out).get("training", {})
    return "progress_history" in record and record.get("epochs_done") == config.train.epochs


def fit_progress_head(config: Config, model, vocab, record: dict, history: list[dict]) -> list[dict]:
    """Train the progress head on every frame of the demonstrations and save the checkpoint with it (the
    hinge phase's trainer state stays beside it, so `--resume` knows both phases are done)."""
    rows = progress_set(config.data, config.k, videos=config.videos, negatives=config.progress_negatives,
                        seed=config.seed + PROGRESS_OFFSET)
    if len(rows.targets) == 0:  # e.g. a real video detected every few frames: the score is still trained
        if config.progress_only:
            raise DatasetError(f"{config.data}: no demonstration moves its subject enough (in frames with both "
                               "objects detected) to learn progress from; use more --videos or detect every frame")
        Console().print(f"note: no progress head: no demonstration of {config.data} moves its subject enough (in "
                        "frames with both objects detected) to learn progress from", markup=False)
        return []
    settings = ProgressSettings(epochs=config.progress_epochs, shift=config.shift, seed=config.seed + PROGRESS_OFFSET)
    progress_history = train_progress(model, vocab, rows, settings, progress=config.progress)
    training = {"command": "finetune", "config": record, "epochs_done": len(history), "history": history}
    if config.progress_only:  # say how the kept score and threshold were trained
        training = {"command": "finetune", "config": record, "progress_only": True,
                    "init_training": read_config(config.init).get("training", {})}
    save_checkpoint(config.out, model, vocab, training | {"progress_rows": len(rows.targets),
                                                          "progress_history": progress_history})
    return progress_history


def run(config: Config) -> None:
    """Fine-tune, save the checkpoint, print a summary; store URLs are read and written through local copies."""
    with staged(config.out) as out:
        _run(replace(config, data=fetch(config.data), init=fetch(config.init, what="--init"), out=out))


def _run(config: Config) -> None:
    model, _, demos, history = finetune(config)
    if config.progress_only:
        rows = read_config(config.out)["training"]["progress_rows"]
        Console().print(f"[bold]{escape(str(config.out))}[/]: the score and threshold of {escape(str(config.init))} "
                        "with a progress head "
                        f"trained on {rows} frames of {demos.segments} segments")
        return
    last = history[-1] if history else {}
    Console().print(
        f"[bold]{escape(str(config.out))}[/]: fine-tuned ({config.negatives} negatives, "
        f"{'from ' + escape(str(config.init)) if config.init else 'from scratch'}) on {demos.segments} segments "
        f"({len(demos.positives)} positive / {len(demos.negatives)} negative frames{_skipped(demos.skipped)}); "
        f"final hinge {last.get('hinge', float('nan')):.3f}, "
        f"pair accuracy {last.get('pair_accuracy', float('nan')):.3f}"
    )


def _skipped(skipped: dict[str, int]) -> str:
    """``; skipped 2 without boxes, ...`` for the summary line, or nothing when nothing was skipped."""
    return "; skipped " + ", ".join(f"{n} {reason}" for reason, n in skipped.items()) if skipped else ""
