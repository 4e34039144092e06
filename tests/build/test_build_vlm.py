"""The vlm annotator's plumbing on a tiny randomly initialised Qwen2.5-VL (no weights exist here)."""

from __future__ import annotations

import numpy as np
import pytest

from wild_drive.data.annotators.base import SCENE_SLOTS
from wild_drive.data.annotators.vlm import postprocess
from wild_drive.registry import build

SPECIALS = [
    "<unk>",
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|image_pad|>",
    "<|video_pad|>",
]


def save_tiny_vlm(folder):
    """A 1-layer Qwen2.5-VL with a word-level tokenizer over the answer words, saved like a snapshot."""
    import torch
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import (
        PreTrainedTokenizerFast,
        Qwen2_5_VLConfig,
        Qwen2_5_VLForConditionalGeneration,
        Qwen2_5_VLProcessor,
        Qwen2VLImageProcessor,
        Qwen2VLVideoProcessor,
    )

    from wild_drive.vocab import vocabularies

    words = sorted({w for values in vocabularies().values() for v in values for w in v.split("_")})
    vocab = {t: i for i, t in enumerate(SPECIALS + words)}
    backend = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    backend.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=backend,
        unk_token="<unk>",
        eos_token="<|im_end|>",
        pad_token="<|endoftext|>",
        additional_special_tokens=SPECIALS[2:],
    )
    processor = Qwen2_5_VLProcessor(
        image_processor=Qwen2VLImageProcessor(min_pixels=28 * 28 * 4, max_pixels=28 * 28 * 16),
        tokenizer=tokenizer,
        video_processor=Qwen2VLVideoProcessor(),
    )
    config = Qwen2_5_VLConfig(
        text_config=dict(
            vocab_size=len(vocab),
            hidden_size=32,
            intermediate_size=64,
            num_hidden_layers=1,
            num_attention_heads=2,
            num_key_value_heads=1,
            max_position_embeddings=512,
            bos_token_id=1,
            eos_token_id=3,
            pad_token_id=1,
            rope_scaling={"type": "mrope", "mrope_section": [2, 3, 3]},
        ),
        vision_config=dict(
            depth=1,
            hidden_size=32,
            intermediate_size=64,
            num_heads=2,
            out_hidden_size=32,
            patch_size=14,
            spatial_merge_size=2,
            temporal_patch_size=2,
            window_size=56,
            fullatt_block_indexes=[0],
        ),
        image_token_id=vocab["<|image_pad|>"],
        video_token_id=vocab["<|video_pad|>"],
        vision_start_token_id=vocab["<|vision_start|>"],
        vision_end_token_id=vocab["<|vision_end|>"],
    )
    torch.manual_seed(0)
    Qwen2_5_VLForConditionalGeneration(config).save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


class FakeFrame:
    paths: dict = {}

    def image(self):
        return np.random.default_rng(0).integers(0, 255, (72, 128, 3), dtype=np.uint8)


def test_runs_end_to_end_through_the_postprocessor(tmp_path):
    folder = save_tiny_vlm(tmp_path / "tiny_vlm")
    annotator = build(
        "annotator",
        {
            "name": "vlm",
            "model_path": str(folder),
            "on_unmapped": "default",
            "max_new_tokens": 6,
            "image_size": [112, 56],
        },
    )
    labels = annotator(FakeFrame())
    assert set(annotator.last_answers) == {"weather", "drivable", "terrain", "obstacle", "suggestion"}
    assert all(isinstance(a, str) and a for a in annotator.last_answers.values())  # the model did generate
    parsed = postprocess(annotator.last_answers)
    from wild_drive.data.annotators.scene_text import DEFAULTS

    assert {s: labels[s] for s in SCENE_SLOTS} == {s: parsed.get(s) or DEFAULTS[s] for s in SCENE_SLOTS}


def test_postprocess_reads_template_answers_and_free_text():
    answers = {
        "weather": "Weather: rainy, illumination: twilight.",
        "drivable": "The way is partially blocked, free space to the right.",
        "terrain": "Terrain: mud, difficulty: hard.",
        "obstacle": "No obstacles.",
        "suggestion": "Suggestion: stop.",
    }
    assert postprocess(answers) == {
        "weather": "rainy",
        "illumination": "twilight",
        "availability": "partially_blocked",
        "free_space": "right",
        "terrain": "mud",
        "difficulty": "hard",
        "obstacle": "none",
        "obstacle_direction": "none",
        "obstacle_distance": "none",
        "action": "stop",
    }


def test_missing_weights_name_the_path_and_model(tmp_path):
    with pytest.raises(FileNotFoundError) as info:
        build(
            "annotator",
            {"name": "vlm", "model_path": str(tmp_path / "nowhere"), "model_id": "Qwen/Qwen2.5-VL-72B-Instruct"},
        )
    assert str(tmp_path / "nowhere") in str(info.value) and "Qwen/Qwen2.5-VL-72B-Instruct" in str(info.value)
