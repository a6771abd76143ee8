"""`narrated pretrain`: train the relation module on a static captioned-image set (random negatives).

The stand-in for the paper's Visual Genome pretraining: by default the simulator-rendered static set
of `narrated.reward.static` with its photographic biases (``--bias``); with ``--visual-genome DIR`` a
real Visual Genome folder instead (`narrated.reward.visual_genome`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from narrated.errors import check_fields, validate_on_init


@dataclass(frozen=True)
class Config:
    """Pretrain the relation module on static images."""

    out: Path = Path("checkpoints/pretrained")
    """Checkpoint folder to write (model.safetensors, config.json, vocab.json, static.npz)."""
    images: int = 2000
    """Static images to render (one caption each)."""
    bias: float = 0.8
    """Strength in [0, 1] of the static set's photographic biases (0: a clean set)."""
    visual_genome: Path | None = None
    """A Visual Genome folder (relationships.json + image_data.json) to use instead of rendered images."""
    seed: int = 0
    """Seed of the static set, initialisation and training."""
    epochs: int = 30
    """Passes over the static set."""
    batch_size: int = 64
    """Pairs per optimisation step."""
    lr: float = 3e-3
    """Adam learning rate."""
    margin: float = 1.0
    """Hinge margin between a caption's image and a random other image."""
    embed_dim: int = 32
    """Word embedding size."""
    hidden: int = 32
    """BiLSTM hidden size per direction."""
    with_size: bool = True
    """Spatial features include box width and height."""
    relative: bool = True
    """Pairwise box features in the scorer (`narrated.reward.model.relative_features`)."""
    resume: bool = False
    """Continue an interrupted run from the trainer state saved in `out`."""
    runs: Path = Path("runs")
    """Folder of TensorBoard logs (runs/pretrain__<name>__<seed>__<time>/)."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_fields(self)


def extra_words() -> list[str]:
    """Words every vocabulary knows: catalogue names and synonyms, colours, relation phrases."""
    from narrated.language.relations import SUPPORTED_PHRASES
    from narrated.language.tokenize import tokenize
    from narrated.sim.assets import COLORS, catalogue

    words = {w for spec in catalogue() for name in spec.names for w in tokenize(name)}
    words |= set(COLORS) | {w for phrase in SUPPORTED_PHRASES for w in tokenize(phrase)}
    return sorted(words)


def static_examples(config: Config):
    """The static set the config asks for (rendered, or read from Visual Genome)."""
    from narrated.reward.static import BiasModel, build_static_set

    if config.visual_genome is not None:
        from narrated.reward.visual_genome import load_visual_genome

        return load_visual_genome(config.visual_genome)
    return build_static_set(config.images, config.seed, BiasModel.from_strength(config.bias),
                            progress=config.progress)


def pretrain(config: Config, static=None):
    """Train a fresh relation module on a static set; returns (model, vocab, static set, history)."""
    import torch

    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.pairs import random_negative_sampler
    from narrated.reward.train import TrainSettings, train
    from narrated.reward.vocab import Vocabulary

    static = static if static is not None else static_examples(config)
    if len(static) < 2:
        raise ValueError("pretraining needs at least two static images")
    vocab = Vocabulary.build(static.sentences, extra=extra_words())
    torch.manual_seed(config.seed)
    model = RelationModule(ModelConfig(len(vocab), config.embed_dim, config.hidden, with_size=config.with_size,
                                         relative=config.relative))
    resume = config.out if config.resume else None
    if resume is not None and (config.out / "config.json").is_file():
        from narrated.reward.checkpoint import load_checkpoint

        model, vocab, _ = load_checkpoint(config.out)
    settings = TrainSettings(config.epochs, config.batch_size, config.lr, config.margin, seed=config.seed)
    sampler = random_negative_sampler(static, static, config.with_size)
    history = train(model, vocab, sampler, settings, run_dir=_run_dir(config.runs, "pretrain", config.out, config.seed),
                    resume_from=resume, progress=config.progress,
                    on_epoch=_checkpointer(config.out, model, vocab, "pretrain", asdict(config)))
    return model, vocab, static, history


def _run_dir(runs: Path | None, command: str, out: Path, seed: int) -> Path | None:
    import time

    if runs is None:
        return None
    return Path(runs) / f"{command}__{Path(out).name}__{seed}__{int(time.time())}"


def _checkpointer(out: Path, model, vocab, command: str, config: dict):
    """Save the checkpoint and the trainer state after every epoch (so `--resume` continues)."""
    from narrated.reward.checkpoint import save_checkpoint
    from narrated.reward.train import save_trainer_state

    record = {"command": command, "config": {k: str(v) if isinstance(v, Path) else v for k, v in config.items()}}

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
    """Pretrain, save the checkpoint (and the static set as static.npz), print a summary."""
    from rich.console import Console

    model, vocab, static, history = pretrain(config)
    static.save(config.out / "static.npz")
    last = history[-1] if history else {}
    Console().print(
        f"[bold]{config.out}[/]: pretrained on {len(static)} static images (bias {config.bias}); "
        f"final hinge {last.get('hinge', float('nan')):.3f}, "
        f"pair accuracy {last.get('pair_accuracy', float('nan')):.3f}"
    )
