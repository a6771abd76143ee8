"""The relation module's training and model settings, nested by `narrated pretrain` and `narrated finetune`
(their fields keep flat flags: ``--epochs``, ``--lr``, ``--embed-dim``, not ``--train.epochs``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import tyro

from narrated.errors import PathError, check_fields, holds_policy_checkpoint, validate_on_init


@dataclass(frozen=True)
class RelationTraining:
    """How the relation module is optimised (`narrated.reward.train.TrainSettings`)."""

    epochs: int
    """Passes over the training pairs (fine-tuning: few, a few hundred segments are memorised if trained
    longer)."""
    batch_size: int = 64
    """Pairs per optimisation step."""
    lr: float | None = None
    """Adam learning rate; None: the command's default (pretrain 3e-3; finetune 5e-3 from a pretrained
    --init, whose biased left/right must be undone, and 2e-3 from scratch)."""
    margin: float = 1.0
    """Hinge margin between a positive configuration and its negative."""


@dataclass(frozen=True)
class RelationShape:
    """The shape of a freshly built relation module (`narrated.reward.model.ModelConfig`); a model loaded from
    a checkpoint (finetune --init, --resume) keeps the checkpoint's."""

    embed_dim: int = 32
    """Word embedding size."""
    hidden: int = 32
    """BiLSTM hidden size per direction."""
    with_size: bool = True
    """Spatial features include box width and height."""
    relative: bool = True
    """Pairwise box features in the scorer (`narrated.reward.model.relative_features`)."""
    containment: bool = False
    """Bounded containment features in the scorer (`narrated.reward.model.containment_features`)."""
    word_vectors: bool = False
    """Each word also gets its fixed sentence-embedding vector (`narrated.reward.word_vectors`; needs the
    embeddings extra), so unseen objects' names say what kind of thing they are."""


#: How a command nests them: the flags stay flat.
Training = Annotated[RelationTraining, tyro.conf.OmitArgPrefixes]
Shape = Annotated[RelationShape, tyro.conf.OmitArgPrefixes]


class CheckedNested:
    """A command config's checks, its nested settings' fields included: on construction (outside the CLI's
    `narrated.errors.deferred_validation`) and in ``validate()``."""

    def __post_init__(self) -> None:
        validate_on_init(self)

    def validate(self) -> None:
        """Raise `narrated.errors.ConfigError` for a setting out of range or inconsistent with another."""
        check_nested(self)

    def check_paths(self) -> None:
        """Refuse an --out holding a checkpoint of another kind (a policy's), which saving would overwrite."""
        out = getattr(self, "out", None)
        if out is not None and holds_policy_checkpoint(out):
            raise PathError(f"--out {out} holds a policy checkpoint (`narrated train-policy`), which this would "
                            "overwrite; choose another --out")
        if out is not None and "://" not in str(out) and (Path(out) / "meta" / "info.json").is_file():
            raise PathError(f"--out {out} is a dataset; write the checkpoint to a folder of its own")


def check_nested(config: Any) -> None:
    """`narrated.errors.check_fields` on a config and on each dataclass nested in it."""
    check_fields(config)
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if dataclasses.is_dataclass(value):
            check_fields(value)


def flat_record(config: Any) -> dict[str, Any]:
    """A config's fields as one flat JSON-able dict (nested dataclasses' fields in their place, paths as
    strings): the ``config`` a checkpoint records."""
    record: dict[str, Any] = {}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if dataclasses.is_dataclass(value):
            record.update(flat_record(value))
        else:
            record[field.name] = str(value) if isinstance(value, Path) else value
    return record
