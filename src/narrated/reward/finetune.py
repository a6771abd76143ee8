"""`narrated finetune`: fine-tune the relation module on narrated demonstrations.

``--negatives hard`` (HardNeg, the paper's method): each segment's last k frames against its first k
frames, same utterance, same two objects -- and, by default, against the last frames of other
demonstrations of the same two objects whose narrated relation excludes this one
(``--narrated-negatives``; 0 for the paper's recipe). ``--negatives random`` (RandomNeg, the baseline): the same
positives and loss, negatives drawn at random from the static set. Without ``--init`` the module is
trained from scratch (HardNeg-from-scratch).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from narrated.errors import ConfigError, PathError, check_fields, validate_on_init


@dataclass(frozen=True)
class Config:
    """Fine-tune the relation module on narrated demonstrations."""

    data: Path = Path("data/nvd")
    """The narrated-demonstration dataset folder (from `narrated generate`)."""
    out: Path = Path("checkpoints/hardneg")
    """Checkpoint folder to write."""
    init: Path | None = Path("checkpoints/pretrained")
    """Pretrained checkpoint to start from; None trains from scratch."""
    negatives: str = "hard"
    """"hard" (first frames of each demonstration) or "random" (random static images)."""
    static: Path | None = None
    """Static set (.npz) for random negatives; default: static.npz in the --init folder."""
    videos: int | None = 14
    """Use the first this many videos of the dataset (None: all); the paper uses 14."""
    k: int = 3
    """Frames at each end of a demonstration: the first k are negatives, the last k positives."""
    seed: int = 0
    """Seed of initialisation (from scratch), shuffling and negative sampling."""
    epochs: int = 15
    """Passes over the pairs (few: a few hundred segments are memorised if trained longer)."""
    batch_size: int = 64
    """Pairs per optimisation step."""
    lr: float | None = None
    """Adam learning rate; default 5e-3 from a pretrained --init (its biased left/right must be undone),
    2e-3 from scratch."""
    margin: float = 1.0
    """Hinge margin between positive and negative frames."""
    narrated_negatives: int = 3
    """Also this many negatives per last frame from other demonstrations of the same pair whose narrated
    relation excludes this one (`narrated.reward.pairs.narrated_negative_pairs`; 0: only the first frames,
    as in the paper)."""
    reference_negatives: int = 0
    """Also this many negatives per last frame, drawn at random from demonstrations with the same kind
    of reference (the label's noun) and any subject whose narrated relation excludes this one
    (`narrated_negative_pairs` with ``scope="reference"``): "the lego is behind the bowl" is not "in the
    bowl", whoever stands there."""
    any_negatives: int = 0
    """Also this many from demonstrations of any pair whose narrated relation excludes this one
    (``scope="any"``)."""
    mined_negatives: int = 3
    """Also, each epoch, this many negatives per last frame mined from the demonstrations with the same
    kind of reference (any subject) whose narrated relation excludes this one: those the current model
    scores highest (`narrated.reward.pairs.mined_negative_sampler`; hard negatives only); 0: off."""
    shift: float = 0.1
    """Each epoch, move every configuration's boxes together by up to this fraction of the image in x
    and y, and zoom them by up to as much (`narrated.reward.pairs.shifted_sampler`); 0: off."""
    score_bce: float = 0.0
    """Weight of the cross-entropy that also trains the score against the threshold
    (`narrated.reward.train.TrainSettings.score_bce`); 0: off."""
    mined_scope: str = "reference"
    """Where mined negatives come from: "reference" (the same kind of reference object), "any" (every
    demonstration) or "pair" (the same two objects)."""
    later_negatives: int = 0
    """Also this many negatives per demonstration from its later frames that are not its last (arm reaching,
    lifting, carrying; `narrated.reward.pairs.later_negative_frames`). A variant, off by default: in our
    runs it lowered the benchmark (a lifted subject's box looks "behind", and is then taught as not)."""
    relative: bool = True
    """Pairwise box features in the scorer (from scratch only; with --init the checkpoint's choice)."""
    containment: bool = False
    """Bounded containment features in the scorer (`narrated.reward.model.containment_features`; from
    scratch only)."""
    embed_dim: int = 32
    """Word embedding size (from scratch only)."""
    hidden: int = 32
    """BiLSTM hidden size per direction (from scratch only)."""
    resume: bool = False
    """Continue an interrupted run from the trainer state saved in `out`."""
    runs: Path = Path("runs")
    """Folder of TensorBoard logs (runs/finetune__<name>__<seed>__<time>/)."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)

    def check_paths(self) -> None:
        """Raise `narrated.errors.PathError` if random negatives have no static set to draw from."""
        if self.negatives == "random":
            path = self.static or (Path(self.init) / "static.npz" if self.init else None)
            if path is None or not Path(path).is_file():
                raise PathError("random negatives need a static set: pass --static FILE.npz or an --init folder "
                                "with static.npz (written by `narrated pretrain`)")


def grow_vocabulary(model, vocab, sentences: list[str]):
    """Add the words of `sentences` the vocabulary lacks; returns a model with a larger embedding."""
    import torch

    from narrated.language.tokenize import tokenize
    from narrated.reward.model import ModelConfig, RelationModule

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
    grown.load_state_dict(state)
    with torch.no_grad():
        grown.embedding.weight[0].zero_()
    return grown


def initial_model(config: Config, sentences: list[str]):
    """The pretrained model (vocabulary grown by the demonstrations' words) or a fresh one."""
    import torch

    from narrated.reward.checkpoint import load_checkpoint
    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.pretrain import extra_words
    from narrated.reward.vocab import Vocabulary

    # Seeded first: growing the vocabulary initialises the new words' embeddings.
    torch.manual_seed(config.seed)
    if config.resume and (config.out / "config.json").is_file():
        model, vocab, _ = load_checkpoint(config.out)
        return model.train(), vocab
    if config.init is not None:
        model, vocab, _ = load_checkpoint(config.init)
        return grow_vocabulary(model, vocab, sentences).train(), vocab
    vocab = Vocabulary.build(sentences, extra=extra_words())
    model_config = ModelConfig(len(vocab), config.embed_dim, config.hidden, relative=config.relative,
                               containment=config.containment)
    return RelationModule(model_config), vocab


def finetune(config: Config, demos=None, static=None):
    """Fine-tune as configured; returns (model, vocab, demonstration examples, history).

    Args:
        config: the command's settings.
        demos: already-read `DemonstrationExamples` of `config.data` (read if None).
        static: the static `BoxExamples` for random negatives (read if None and needed).
    """
    from narrated.reward.pairs import (
        concatenate_pairs,
        demonstration_examples,
        fixed_sampler,
        hard_negative_pairs,
        mined_negative_sampler,
        narrated_negative_pairs,
        random_negative_sampler,
        shifted_sampler,
    )
    from narrated.reward.pretrain import _checkpointer, _run_dir
    from narrated.reward.scenes import BoxExamples
    from narrated.reward.train import TrainSettings, train

    if config.negatives not in ("hard", "random"):
        raise ConfigError(f"--negatives must be 'hard' or 'random', not {config.negatives!r}")
    demos = demos if demos is not None else demonstration_examples(config.data, config.k, videos=config.videos,
                                                                    later_negatives=config.later_negatives)
    if demos.segments == 0:
        from narrated.demos.format import DatasetError

        why = ", ".join(f"{n} {reason}" for reason, n in demos.skipped.items()) or "the narration has no utterances"
        raise DatasetError(f"{config.data}: no usable demonstration segments ({why}); check the narration and "
                           "the frames' boxes, or use more --videos")
    model, vocab = initial_model(config, demos.sentences)
    with_size = model.config.with_size
    if config.negatives == "hard":
        pairs = hard_negative_pairs(demos, with_size)
        if config.narrated_negatives > 0:
            pairs = concatenate_pairs(pairs, narrated_negative_pairs(demos, with_size, config.narrated_negatives,
                                                                     config.seed))
        for count, scope in ((config.reference_negatives, "reference"), (config.any_negatives, "any")):
            if count > 0:
                pairs = concatenate_pairs(pairs, narrated_negative_pairs(demos, with_size, count, config.seed + 1,
                                                                         scope=scope))
        sampler = fixed_sampler(pairs)
        if config.mined_negatives > 0:
            sampler = mined_negative_sampler(demos, with_size, model, vocab, pairs, config.mined_negatives,
                                             config.mined_scope)
    else:
        if static is None:
            path = config.static or (config.init / "static.npz" if config.init else None)
            if path is None or not Path(path).is_file():
                raise ValueError("random negatives need a static set: pass --static FILE.npz or an --init folder "
                                 "with static.npz (written by `narrated pretrain`)")
            static = BoxExamples.load(path)
        sampler = random_negative_sampler(demos.positives, static, with_size)
    sampler = shifted_sampler(sampler, config.shift, config.shift)
    lr = config.lr if config.lr is not None else (5e-3 if config.init is not None else 2e-3)
    settings = TrainSettings(config.epochs, config.batch_size, lr, config.margin, seed=config.seed,
                             score_bce=config.score_bce)
    history = train(model, vocab, sampler, settings, run_dir=_run_dir(config.runs, "finetune", config.out, config.seed),
                    resume_from=config.out if config.resume else None, progress=config.progress,
                    on_epoch=_checkpointer(config.out, model, vocab, "finetune", asdict(config)))
    return model, vocab, demos, history


def run(config: Config) -> None:
    """Fine-tune, save the checkpoint, print a summary."""
    from rich.console import Console

    _, _, demos, history = finetune(config)
    last = history[-1] if history else {}
    Console().print(
        f"[bold]{config.out}[/]: fine-tuned ({config.negatives} negatives, "
        f"{'from ' + str(config.init) if config.init else 'from scratch'}) on {demos.segments} segments "
        f"({len(demos.positives)} positive / {len(demos.negatives)} negative frames; skipped {demos.skipped}); "
        f"final hinge {last.get('hinge', float('nan')):.3f}, "
        f"pair accuracy {last.get('pair_accuracy', float('nan')):.3f}"
    )
