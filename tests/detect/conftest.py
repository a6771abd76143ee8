"""Fixtures for the open-vocabulary detectors: a tiny random-weight OWLv2 and Grounding DINO saved to folders,
loaded by the real loading path (`narrated.detect.open_vocab.load_pretrained`), since the Hugging Face hub is
not reachable in tests."""

from __future__ import annotations

from pathlib import Path

import pytest


def build_tiny_owlv2(folder: Path, seed: int = 0) -> Path:
    """Write a ~20k-parameter OWLv2 (32-px images, 16-token texts, byte-level tokenizer) into `folder`."""
    import torch
    from transformers import CLIPTokenizer, Owlv2Config, Owlv2ForObjectDetection, Owlv2Processor
    from transformers.convert_slow_tokenizer import bytes_to_unicode
    from transformers.models.owlv2.image_processing_pil_owlv2 import Owlv2ImageProcessorPil

    vocab: dict[str, int] = {}
    for char in bytes_to_unicode().values():
        vocab[char] = len(vocab)
        vocab[f"{char}</w>"] = len(vocab)
    start, end = len(vocab), len(vocab) + 1  # OWLv2 masks queries whose first token id is 0
    vocab.update({"<|startoftext|>": start, "<|endoftext|>": end})
    tokenizer = CLIPTokenizer(vocab=vocab, merges=[], model_max_length=16)
    small = {"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2}
    config = Owlv2Config(
        text_config={**small, "vocab_size": len(vocab), "max_position_embeddings": 16, "bos_token_id": start,
                     "eos_token_id": end, "pad_token_id": end},
        vision_config={**small, "image_size": 32, "patch_size": 8},
        projection_dim=16,
    )
    torch.manual_seed(seed)
    model = Owlv2ForObjectDetection(config)
    with torch.no_grad():  # random box-head weights give degenerate boxes; these give one box per image patch
        model.box_head.dense2.weight.mul_(0.01)
        model.box_head.dense2.bias.zero_()
        model.class_head.logit_scale.weight.mul_(0.1)  # scores stay well inside (0, 1), never saturate at 1
        model.class_head.logit_scale.bias.zero_()
    return _save(folder, model, Owlv2Processor(image_processor=Owlv2ImageProcessorPil(size={"height": 32, "width": 32}),
                                               tokenizer=tokenizer))


def _save(folder: Path, model, processor) -> Path:
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


@pytest.fixture(scope="session")
def tiny_owlv2(tmp_path_factory) -> Path:
    """The folder of a tiny random-weight OWLv2 (built once per session)."""
    return _tiny(tmp_path_factory, "owlv2", build_tiny_owlv2)


def _tiny(tmp_path_factory, name: str, build) -> Path:
    pytest.importorskip("transformers")
    return build(tmp_path_factory.mktemp(name))



def vocabulary() -> list[str]:
    """A BERT word-piece vocabulary of letters, with the ids Grounding DINO hard-codes for its special tokens
    ([CLS] 101, [SEP] 102, "." 1012, "?" 1029: `transformers.models.grounding_dino` masks text at them)."""
    words = ["[PAD]"] + [f"[unused{i}]" for i in range(100)] + ["[CLS]", "[SEP]", "[MASK]", "[UNK]"]
    letters = list("abcdefghijklmnopqrstuvwxyz0123456789")
    words += letters + [f"##{c}" for c in letters] + list(",'-")
    for token, index in ((".", 1012), ("?", 1029)):
        words += [f"[unused{i}]" for i in range(len(words), index)] + [token]
    return words


def build_tiny_grounding_dino(folder: Path, seed: int = 0) -> Path:
    """Write a ~315k-parameter Grounding DINO (Swin of 8 channels, 1-layer BERT of 16, 12 queries, images
    resized to 32-64 px, a letter-level word-piece tokenizer) into `folder`."""
    import torch
    from transformers import (
        BertTokenizerFast,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoProcessor,
    )
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import (
        GroundingDinoImageProcessorPil,
    )

    words = vocabulary()
    tokenizer = BertTokenizerFast(vocab={w: i for i, w in enumerate(words)}, model_max_length=64)
    config = GroundingDinoConfig(
        backbone_config={"model_type": "swin", "embed_dim": 8, "depths": [1, 1, 1, 1], "num_heads": [1, 1, 1, 1],
                         "window_size": 2, "image_size": 32, "patch_size": 4, "out_indices": [2, 3, 4]},
        text_config={"model_type": "bert", "vocab_size": len(words), "max_position_embeddings": 64,
                     "hidden_size": 16, "num_hidden_layers": 1, "num_attention_heads": 2, "intermediate_size": 32},
        d_model=64,  # the input projections' GroupNorm has 32 groups (and a 1-pixel level needs 2 channels each)
        encoder_layers=1, decoder_layers=2,  # one decoder layer breaks the tied box-head keys
        encoder_ffn_dim=32, decoder_ffn_dim=32, encoder_attention_heads=2, decoder_attention_heads=2,
        num_queries=12, encoder_n_points=1, decoder_n_points=1, max_text_len=64,
    )
    torch.manual_seed(seed)
    model = GroundingDinoForObjectDetection(config)
    with torch.no_grad():  # random weights give token probabilities near 1; these keep them spread in (0, 1)
        model.model.decoder.layer_norm.weight.mul_(0.05)
        model.model.decoder.layer_norm.bias.zero_()
    resize = GroundingDinoImageProcessorPil(size={"shortest_edge": 32, "longest_edge": 64})
    return _save(folder, model, GroundingDinoProcessor(image_processor=resize, tokenizer=tokenizer))


@pytest.fixture(scope="session")
def tiny_grounding_dino(tmp_path_factory) -> Path:
    """The folder of a tiny random-weight Grounding DINO (built once per session)."""
    return _tiny(tmp_path_factory, "grounding-dino", build_tiny_grounding_dino)



class _RealWeights:
    """Find a local copy of a real model ($VARIABLE, a folder, else the Hugging Face cache; skip without one)
    and count how many ground-truth boxes its detections hit."""

    def __call__(self, variable: str, model: str) -> str:
        import os

        if os.environ.get(variable):
            return os.environ[variable]
        try:
            from huggingface_hub import try_to_load_from_cache

            cached = try_to_load_from_cache(model, "config.json")
        except Exception:  # noqa: BLE001 - any failure means no usable cache
            cached = None
        if not isinstance(cached, str):
            pytest.skip(f"no local copy of {model}: set {variable}=DIR after "
                        f"`huggingface-cli download {model} --local-dir DIR`")
        return model

    @staticmethod
    def hits(found, truth) -> int:
        """Ground-truth boxes (dataset rows) overlapped by a detection of their label by IoU > 0.3."""
        count = 0
        for row in truth:
            boxes = [d.box for d in found if d.label == row["label"]]
            count += any(_iou(b, (row["x1"], row["y1"], row["x2"], row["y2"])) > 0.3 for b in boxes)
        return count


def _iou(a, b) -> float:
    inter = max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


@pytest.fixture
def real_weights() -> _RealWeights:
    """`real_weights(VARIABLE, MODEL_ID)`: a local copy of a real model or a skip; `.hits(found, truth)`."""
    return _RealWeights()
