"""Self-describing checkpoints of the relation module: a folder with ``model.safetensors``,
``config.json`` (format version, model sizes, training record, SHA-256 of the other files) and
``vocab.json``. Loading never unpickles; a file of another version or a changed file is refused with
a message that says what to do. Training state for resuming lives beside it in ``trainer.safetensors``
+ ``trainer.json`` (optimizer moments, step, RNG), which `load_checkpoint` ignores.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from narrated.atomic import write_json
from narrated.errors import NarratedError, non_finite_tensor, size_problem

#: Written by this narrated: 2 = the model may have a progress head (``model.progress``).
CHECKPOINT_FORMAT = 2
#: Read by this narrated: format 1 (no progress head) loads as a model without one.
READABLE_FORMATS = (1, 2)
FILES = ("model.safetensors", "vocab.json")


class CheckpointError(NarratedError):
    """A checkpoint folder is missing, of another format version, or its files were changed."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(folder: str | Path, model, vocab, record: dict[str, Any] | None = None,
                    extra: Callable[[Path], None] | None = None) -> Path:
    """Write `model` (a `RelationModule`) and `vocab` into `folder`, all files as one commit.

    The files are written into ``folder/.pending``, which is renamed ``.commit`` once complete and then
    moved into place; a kill at any moment leaves the previous checkpoint or the new one (`recover`
    finishes or drops an interrupted save), never a mix whose SHA-256 record does not match.

    Args:
        folder: created if missing.
        model: the relation module.
        vocab: its `Vocabulary`.
        record: how it was trained (command, config, seed, losses), stored in config.json.
        extra: writes further files into the staging folder it is given (the trainer state), so that
            they change together with the checkpoint.
    """
    from safetensors.torch import save_file

    import narrated

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    recover(folder)
    staging = folder / PENDING
    staging.mkdir()
    try:
        state = {name: tensor.detach().cpu().contiguous() for name, tensor in model.state_dict().items()}
        save_file(state, str(staging / "model.safetensors"), metadata={"format": "narrated-relation-module"})
        write_json(staging / "vocab.json", vocab.to_json())
        write_json(
            staging / "config.json",
            {
                "format_version": CHECKPOINT_FORMAT,
                "narrated_version": narrated.__version__,
                "model": model.config.to_dict(),
                "training": record or {},
                "sha256": {name: _sha256(staging / name) for name in FILES},
            },
        )
        if extra is not None:
            extra(staging)
    except BaseException:  # a failed write (full disk, Ctrl-C): drop the incomplete staging, as recover() would
        shutil.rmtree(staging, ignore_errors=True)
        raise
    os.replace(staging, folder / COMMIT)  # the new checkpoint is decided here
    recover(folder)
    return folder


#: Staging folders of `save_checkpoint`: being written (dropped on recovery), complete (moved into place).
PENDING, COMMIT = ".pending", ".commit"


def recover(folder: str | Path) -> None:
    """Finish a `save_checkpoint` that a kill interrupted: move a complete ``.commit`` into place, drop
    an incomplete ``.pending``. Does nothing (and writes nothing) in a folder without either."""
    folder = Path(folder)
    commit, pending = folder / COMMIT, folder / PENDING
    if commit.is_dir():
        # The records last: a folder whose trainer.json is in place has every other file of that commit,
        # and one with the new config.json is recovered by the `read_config` that resuming starts with.
        last = {"config.json": 1, "trainer.json": 2}
        for name in sorted((p.name for p in commit.iterdir()), key=lambda n: (last.get(n, 0), n)):
            os.replace(commit / name, folder / name)
        commit.rmdir()
    if pending.is_dir():
        shutil.rmtree(pending)


def read_config(folder: str | Path) -> dict[str, Any]:
    """The checked ``config.json`` of a checkpoint folder.

    Raises:
        CheckpointError: missing folder/file, unreadable JSON, or another format version.
    """
    folder = Path(folder)
    path = folder / "config.json"
    if (folder / COMMIT).is_dir() or (folder / PENDING).is_dir():
        recover(folder)
    if not path.is_file():
        raise CheckpointError(
            f"{folder} is not a reward checkpoint: {path.name} is missing (train one with `narrated finetune`)"
        )
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CheckpointError(f"{path} is not valid JSON ({error}); re-train or re-copy the checkpoint") from error
    if not isinstance(config, dict):
        raise CheckpointError(f"{path} holds {json.dumps(config)[:40]}, not a JSON object; re-train or re-copy "
                              "the checkpoint")
    if "obs_mode" in config:
        raise CheckpointError(f"{folder} is a policy checkpoint (`narrated train-policy`), not a reward checkpoint; "
                              "give a folder written by `narrated pretrain` or `narrated finetune`")
    version = config.get("format_version")
    if version not in READABLE_FORMATS:
        raise CheckpointError(
            f"{folder} is a reward checkpoint of format version {version!r}, but this narrated reads versions "
            f"{', '.join(map(str, READABLE_FORMATS))}; re-train it with `narrated finetune`, or install the narrated "
            f"release that wrote it ({config.get('narrated_version', 'unknown')})"
        )
    return config


def load_checkpoint(folder: str | Path):
    """Load a checkpoint folder into ``(RelationModule in eval mode, Vocabulary, config dict)``.

    Raises:
        CheckpointError: see `read_config`; a file is missing or its SHA-256 differs from the record
            (the file was changed after saving); a weight is NaN or infinite; the weights do not fit the
            recorded model sizes.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from narrated.reward.model import ModelConfig, RelationModule
    from narrated.reward.vocab import Vocabulary
    from narrated.staging import fetch

    folder = fetch(folder, what="checkpoint")  # a store URL: its local copy
    config = read_config(folder)
    problem = size_problem(config.get("model", {}))  # before torch builds anything of these sizes
    if problem:
        raise CheckpointError(f"{folder / 'config.json'}: {problem}; the file is damaged or was edited: re-train "
                              "or re-copy the checkpoint")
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
    problem = non_finite_tensor(state)
    if problem:
        raise CheckpointError(f"{folder / 'model.safetensors'}: {problem} (a diverged training run saves such "
                              "weights); re-train it, e.g. with a lower --lr, or use an earlier checkpoint")
    if model_config.vocab_size != len(vocab):
        raise CheckpointError(f"{folder}: vocab.json has {len(vocab)} words, the model {model_config.vocab_size}")
    model = RelationModule(model_config)
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        detail = " ".join(str(error).split())
        detail = detail if len(detail) <= 240 else detail[:240] + " ..."
        raise CheckpointError(f"{folder}: the weights do not fit the model in config.json ({detail}); re-train or "
                              "re-copy the checkpoint") from error
    return model.eval(), vocab, config
