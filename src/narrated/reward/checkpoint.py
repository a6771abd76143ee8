"""Self-describing checkpoints of the relation module: a folder with ``model.safetensors``,
``config.json`` (format version, model sizes, training record, SHA-256 of the other files) and
``vocab.json``. Loading never unpickles; a file of another version or a changed file is refused with
a message that says what to do. Training state for resuming lives beside it in ``trainer.safetensors``
+ ``trainer.json`` (optimizer moments, step, RNG), which `load_checkpoint` ignores.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from narrated.demos.format import atomic_path, write_json
from narrated.errors import NarratedError

CHECKPOINT_FORMAT = 1
FILES = ("model.safetensors", "vocab.json")


class CheckpointError(NarratedError):
    """A checkpoint folder is missing, of another format version, or its files were changed."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(folder: str | Path, model, vocab, record: dict[str, Any] | None = None) -> Path:
    """Write `model` (a `RelationModule`) and `vocab` into `folder`, atomically file by file.

    Args:
        folder: created if missing.
        model: the relation module.
        vocab: its `Vocabulary`.
        record: how it was trained (command, config, seed, losses), stored in config.json.
    """
    from safetensors.torch import save_file

    import narrated

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {name: tensor.detach().cpu().contiguous() for name, tensor in model.state_dict().items()}
    with atomic_path(folder / "model.safetensors") as tmp:
        save_file(state, str(tmp), metadata={"format": "narrated-relation-module"})
    write_json(folder / "vocab.json", vocab.to_json())
    write_json(
        folder / "config.json",
        {
            "format_version": CHECKPOINT_FORMAT,
            "narrated_version": narrated.__version__,
            "model": model.config.to_dict(),
            "training": record or {},
            "sha256": {name: _sha256(folder / name) for name in FILES},
        },
    )
    return folder


def read_config(folder: str | Path) -> dict[str, Any]:
    """The checked ``config.json`` of a checkpoint folder.

    Raises:
        CheckpointError: missing folder/file, unreadable JSON, or another format version.
    """
    folder = Path(folder)
    path = folder / "config.json"
    if not path.is_file():
        raise CheckpointError(
            f"{folder} is not a reward checkpoint: {path.name} is missing (train one with `narrated finetune`)"
        )
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CheckpointError(f"{path} is not valid JSON ({error}); re-train or re-copy the checkpoint") from error
    version = config.get("format_version")
    if version != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{folder} is a reward checkpoint of format version {version!r}, but this narrated reads version "
            f"{CHECKPOINT_FORMAT}; re-train it with `narrated finetune`, or install the narrated release "
            f"that wrote it ({config.get('narrated_version', 'unknown')})"
        )
    return config


def load_checkpoint(folder: str | Path):
    """Load a checkpoint folder into ``(RelationModule in eval mode, Vocabulary, config dict)``.

    Raises:
        CheckpointError: see `read_config`; a file is missing or its SHA-256 differs from the record
            (the file was changed after saving); the weights do not fit the recorded model sizes.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.vocab import Vocabulary

    folder = Path(folder)
    config = read_config(folder)
    for name in FILES:
        path = folder / name
        if not path.is_file():
            raise CheckpointError(f"{path} is missing; the checkpoint is incomplete — re-train or re-copy it")
        expected = config.get("sha256", {}).get(name)
        if expected != _sha256(path):
            raise CheckpointError(
                f"{path} does not match the SHA-256 recorded in config.json: the file was changed or corrupted "
                "after saving; re-train or re-copy the checkpoint"
            )
    try:
        vocab = Vocabulary.from_json(json.loads((folder / "vocab.json").read_text(encoding="utf-8")))
        model_config = ModelConfig(**config["model"])
        state = load_file(str(folder / "model.safetensors"))
    except (ValueError, TypeError, KeyError, SafetensorError) as error:
        raise CheckpointError(f"{folder}: cannot read the checkpoint ({error}); re-train it") from error
    if model_config.vocab_size != len(vocab):
        raise CheckpointError(f"{folder}: vocab.json has {len(vocab)} words, the model {model_config.vocab_size}")
    model = RelationModule(model_config)
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise CheckpointError(f"{folder}: the weights do not fit the model in config.json ({error})") from error
    return model.eval(), vocab, config
