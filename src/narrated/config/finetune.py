"""The config of `narrated finetune` (`narrated.reward.finetune`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from narrated.config.choices import Negatives, NegativeScope
from narrated.config.relation_training import CheckedNested, RelationShape, RelationTraining, Shape, Training
from narrated.errors import ConfigError, PathError

#: Adam learning rates when --lr is None: from a pretrained --init (its biased left/right must be undone),
#: and from scratch.
DEFAULT_LR_PRETRAINED, DEFAULT_LR_SCRATCH = 5e-3, 2e-3


@dataclass(frozen=True)
class Config(CheckedNested):
    """Fine-tune the relation module on narrated demonstrations."""

    data: str | Path = Path("data/nvd")
    """The narrated-demonstration dataset folder (from `narrated generate`); or a store URL (``s3://...``)."""
    out: str | Path = Path("checkpoints/hardneg")
    """Checkpoint folder to write; or a store URL (written locally, uploaded when done)."""
    init: str | Path | None = Path("checkpoints/pretrained")
    """Pretrained checkpoint to start from (a folder or a store URL); None trains from scratch."""
    negatives: Negatives = "hard"
    """"hard" (first frames of each demonstration) or "random" (random static images)."""
    static: Path | None = None
    """Static set (.npz) for random negatives; default: static.npz in the --init folder."""
    videos: int | None = 14
    """Use the first this many videos of the dataset (None: all); the paper uses 14."""
    k: int = 3
    """Frames at each end of a demonstration: the first k are negatives, the last k positives."""
    seed: int = 0
    """Seed of initialisation (from scratch), shuffling and negative sampling."""
    train: Training = RelationTraining(epochs=15)
    """How the relation module is optimised (its flags are flat: --epochs, not --train.epochs)."""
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
    sentence_negatives: int = 0
    """Also this many negatives per last frame that change the sentence, not the frame: the utterance with
    another relation the narrated one excludes ("in the bowl" -> "on the bowl",
    `narrated.reward.pairs.sentence_negative_pairs`); 0: off."""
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
    mined_scope: NegativeScope = "reference"
    """Where mined negatives come from: "reference" (the same kind of reference object), "any" (every
    demonstration) or "pair" (the same two objects)."""
    later_negatives: int = 0
    """Also this many negatives per demonstration from its later frames that are not its last (arm reaching,
    lifting, carrying; `narrated.reward.pairs.later_negative_frames`). A variant, off by default: in our
    runs it lowered the benchmark (a lifted subject's box looks "behind", and is then taught as not)."""
    progress_epochs: int = 20
    """Then train the progress head (dense per-frame progress toward the goal, `narrated.reward.progress`)
    for this many epochs on every frame of every demonstration; the score and threshold are not changed
    by it. 0: no progress head (a checkpoint like those of narrated before it)."""
    progress_only: bool = False
    """Only add a progress head to the --init checkpoint: its score and threshold are kept exactly (no hinge
    training), e.g. to give a checkpoint of an earlier narrated the dense progress signal."""
    progress_negatives: int = 3
    """Progress-head negatives (target 0) per demonstration: last frames of other demonstrations of the
    same pair whose narrated relation excludes its own."""
    model: Shape = RelationShape()
    """The shape of a freshly built relation module; one loaded from a checkpoint keeps its own."""
    resume: bool = False
    """Continue an interrupted run from the trainer state saved in `out`."""
    runs: Path | None = Path("runs")
    """Folder of TensorBoard logs (runs/finetune__<name>__<seed>__<time>/); None: no logs."""
    progress: bool = True
    """Show progress bars."""

    def validate(self) -> None:
        """Also: --progress-only needs an --init to add the head to, and progress epochs to train it."""
        super().validate()
        if self.progress_only and (self.init is None or self.progress_epochs == 0):
            raise ConfigError("--progress-only adds a progress head to the --init checkpoint: give --init DIR and "
                              "--progress-epochs of at least 1")

    def check_paths(self) -> None:
        """Raise `narrated.errors.PathError` if random negatives have no static set to draw from."""
        super().check_paths()
        if self.negatives == "random":
            self.static_path()

    def static_path(self) -> Path:
        """The static set random negatives are drawn from (--static, or static.npz in --init).

        Raises:
            narrated.errors.PathError: there is none.
        """
        path = self.static or (Path(self.init) / "static.npz" if self.init else None)
        if path is None or not Path(path).is_file():
            raise PathError("random negatives need a static set: pass --static FILE.npz or an --init folder "
                            "with static.npz (written by `narrated pretrain`)")
        return Path(path)

    def learning_rate(self) -> float:
        """The Adam learning rate this run uses (--lr, or the default for --init or from scratch)."""
        if self.train.lr is not None:
            return self.train.lr
        return DEFAULT_LR_PRETRAINED if self.init is not None else DEFAULT_LR_SCRATCH
