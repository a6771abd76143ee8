"""Fixtures for the open-vocabulary detector: a tiny random-weight OWLv2 saved to a folder, loaded by the
real loading path (`narrated.detect.owl.load_owlv2`), since the Hugging Face hub is not reachable in tests."""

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
    model.save_pretrained(folder)
    processor = Owlv2Processor(image_processor=Owlv2ImageProcessorPil(size={"height": 32, "width": 32}),
                               tokenizer=tokenizer)
    processor.save_pretrained(folder)
    return folder


@pytest.fixture(scope="session")
def tiny_owlv2(tmp_path_factory) -> Path:
    """The folder of a tiny random-weight OWLv2 (built once per session)."""
    pytest.importorskip("transformers")
    return build_tiny_owlv2(tmp_path_factory.mktemp("owlv2"))
