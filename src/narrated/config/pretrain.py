"""The config of `narrated pretrain` (`narrated.reward.pretrain`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.config.relation_training import CheckedNested, RelationShape, RelationTraining, Shape, Training

#: Adam learning rate of pretraining when --lr is None.
DEFAULT_LR = 3e-3


@dataclass(frozen=True)
class Config(CheckedNested):
    """Pretrain the relation module on static images."""

    out: str | Path = Path("checkpoints/pretrained")
    """Checkpoint folder to write (model.safetensors, config.json, vocab.json, static.npz); or a store URL
    (written locally, uploaded when done)."""
    images: int = 2000
    """Static images to render (one caption each)."""
    bias: float = 0.8
    """Strength in [0, 1] of the static set's photographic biases (0: a clean set)."""
    visual_genome: str | Path | None = None
    """A Visual Genome folder (relationships.json + image_data.json; or its store URL) to use instead of rendered
    images."""
    seed: int = 0
    """Seed of the static set, initialisation and training."""
    train: Training = RelationTraining(epochs=30, lr=DEFAULT_LR)
    """How the relation module is optimised (its flags are flat: --epochs, not --train.epochs)."""
    model: Shape = RelationShape()
    """The shape of a freshly built relation module; one loaded from a checkpoint keeps its own."""
    resume: bool = False
    """Continue an interrupted run from the trainer state saved in `out`."""
    runs: Path | None = Path("runs")
    """Folder of TensorBoard logs (runs/pretrain__<name>__<seed>__<time>/); None: no logs."""
    progress: bool = True
    """Show progress bars."""

    def learning_rate(self) -> float:
        """The Adam learning rate this run uses (--lr, or `DEFAULT_LR`)."""
        return self.train.lr if self.train.lr is not None else DEFAULT_LR
