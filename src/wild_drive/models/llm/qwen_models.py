"""The registered Qwen2 backbones: ``qwen2_tiny`` (random, CPU), ``qwen2_5_0_5b`` and ``qwen2_5_3b``.

The pretrained ones load a Hugging Face snapshot from ``weights_dir`` (or the local HF cache) with
``local_files_only=True``; ``init: random`` builds the same architecture with random weights for
latency benchmarks (``pretrained`` is then False and a warning says so).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wild_drive.models.llm.base import MissingWeightsError
from wild_drive.models.llm.lora import DEFAULT_TARGET_MODULES
from wild_drive.models.llm.qwen import QwenBackbone
from wild_drive.registry import register

log = logging.getLogger(__name__)

QWEN_VOCAB_SIZE = 151936  # Qwen2.5's embedding rows (the tokenizer uses 151665 of them)
DEFAULT_LORA = {"r": 16, "alpha": 16, "dropout": 0.05, "target_modules": list(DEFAULT_TARGET_MODULES)}
# Architecture of the released checkpoints (their config.json), for ``init: random``.
QWEN2_5_SHAPES: dict[str, dict[str, Any]] = {
    "Qwen/Qwen2.5-0.5B-Instruct": dict(
        hidden_size=896,
        intermediate_size=4864,
        num_hidden_layers=24,
        num_attention_heads=14,
        num_key_value_heads=2,
        tie_word_embeddings=True,
    ),
    "Qwen/Qwen2.5-3B-Instruct": dict(
        hidden_size=2048,
        intermediate_size=11008,
        num_hidden_layers=36,
        num_attention_heads=16,
        num_key_value_heads=2,
        tie_word_embeddings=True,
    ),
}


def qwen2_config(**shape: Any) -> Any:
    """A ``Qwen2Config`` with Qwen2.5's vocabulary, RoPE and norms, and the given shape."""
    from transformers import Qwen2Config

    defaults = dict(
        vocab_size=QWEN_VOCAB_SIZE,
        max_position_embeddings=32768,
        rope_theta=1_000_000.0,
        rms_norm_eps=1e-6,
        hidden_act="silu",
        bos_token_id=151643,
        eos_token_id=151645,
        pad_token_id=151643,
        use_sliding_window=False,
    )
    config = Qwen2Config(**{**defaults, **shape})
    config._attn_implementation = "sdpa"
    return config


def _torch_dtype(name: str | None) -> Any:
    import torch

    if name in (None, "auto"):
        return None
    if not hasattr(torch, str(name)) or not isinstance(getattr(torch, str(name)), torch.dtype):
        raise ValueError(f"llm.dtype: {name!r} is not a torch dtype (float32, bfloat16, float16)")
    return getattr(torch, str(name))


def _random_model(config: Any, dtype: str | None, seed: int | None) -> Any:
    import torch
    from transformers import Qwen2ForCausalLM

    if seed is not None:
        torch.manual_seed(seed)
    model = Qwen2ForCausalLM(config)
    torch_dtype = _torch_dtype(dtype)
    return model.to(torch_dtype) if torch_dtype is not None else model


def resolve_snapshot(model_id: str, weights_dir: str | Path | None, hf_cache_dir: str | None = None) -> str:
    """The folder holding ``model_id``'s snapshot: ``weights_dir`` if it has a config.json, else the HF cache."""
    if weights_dir is not None and (Path(weights_dir) / "config.json").is_file():
        return str(weights_dir)
    try:
        from huggingface_hub import snapshot_download

        return snapshot_download(model_id, local_files_only=True, cache_dir=hf_cache_dir)
    except Exception:  # any miss of the offline cache is the same fault for the user
        raise MissingWeightsError(model_id=model_id, path=None if weights_dir is None else str(weights_dir)) from None


def _quantization(load_in_4bit: bool) -> dict[str, Any]:
    if not load_in_4bit:
        return {}
    import torch

    if not torch.cuda.is_available():
        raise RuntimeError("llm.load_in_4bit needs a CUDA GPU (bitsandbytes 4-bit kernels); none is visible")
    try:
        import bitsandbytes  # noqa: F401
    except ImportError as err:
        raise RuntimeError("llm.load_in_4bit needs the 'bitsandbytes' package, which is not installed") from err
    from transformers import BitsAndBytesConfig

    quant = BitsAndBytesConfig(
        load_in_4bit=True,
        bnb_4bit_quant_type="nf4",
        bnb_4bit_compute_dtype=torch.bfloat16,
        bnb_4bit_use_double_quant=True,
    )
    return {"quantization_config": quant, "device_map": {"": torch.cuda.current_device()}}


class PretrainedQwen(QwenBackbone):
    """A released Qwen2.5-Instruct checkpoint (``init: pretrained``) or its architecture at random."""

    model_id: str

    def __init__(
        self,
        *,
        weights_dir: str | None = None,
        hf_cache_dir: str | None = None,
        init: str = "pretrained",
        dtype: str | None = "auto",
        load_in_4bit: bool = False,
        lora: Mapping[str, Any] | None = None,
        cache_dir: str | None = None,
        seed: int | None = None,
        questions: Sequence[str] | Mapping[str, str] | None = None,
        system_prompt: str | None = None,
        instruction: str | None = None,
        padding_side: str = "right",
        gradient_checkpointing: bool = False,
        head_dtype: str = "auto",
        head_skip_below: float = 0.0,
        bridge_positions: str = "attended",
        prompt_layout: str = "paper",
    ) -> None:
        if init == "pretrained":
            model, tokenizer = self._load(weights_dir, hf_cache_dir, dtype, load_in_4bit)
        elif init == "random":
            if load_in_4bit:
                raise ValueError("llm.load_in_4bit applies to pretrained weights only (init: random was asked)")
            from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

            message = (
                f"{type(self).__name__}: RANDOM WEIGHTS with the architecture of {self.model_id} "
                "(init=random, for latency benchmarks only; pretrained=False)"
            )
            warnings.warn(message, stacklevel=2)
            log.warning(message)
            model = _random_model(qwen2_config(**QWEN2_5_SHAPES[self.model_id]), dtype, seed)
            tokenizer = build_qwen2_5_tokenizer(cache_dir)
        else:
            raise ValueError(f"llm.init must be 'pretrained' or 'random', got {init!r}")
        if load_in_4bit and lora is not None:
            from peft import prepare_model_for_kbit_training

            model = prepare_model_for_kbit_training(model, use_gradient_checkpointing=gradient_checkpointing)
        super().__init__(
            model=model,
            tokenizer=tokenizer,
            pretrained=init == "pretrained",
            lora=lora,
            questions=questions,
            system_prompt=system_prompt,
            instruction=instruction,
            padding_side=padding_side,
            gradient_checkpointing=gradient_checkpointing,
            head_dtype=head_dtype,
            head_skip_below=head_skip_below,
            bridge_positions=bridge_positions,
            prompt_layout=prompt_layout,
        )

    def _load(
        self, weights_dir: str | None, hf_cache_dir: str | None, dtype: str | None, load_in_4bit: bool
    ) -> tuple[Any, Any]:
        snapshot = resolve_snapshot(self.model_id, weights_dir, hf_cache_dir)  # raises before transformers is involved
        from transformers import AutoTokenizer, Qwen2ForCausalLM

        kwargs = _quantization(load_in_4bit)
        torch_dtype = _torch_dtype(dtype)
        model = Qwen2ForCausalLM.from_pretrained(
            snapshot,
            local_files_only=True,
            dtype=torch_dtype if torch_dtype is not None else "auto",
            attn_implementation="sdpa",
            **kwargs,
        )
        tokenizer = AutoTokenizer.from_pretrained(snapshot, local_files_only=True)
        log.info("loaded %s from %s", self.model_id, snapshot)
        return model, tokenizer


@register("llm", "qwen2_5_0_5b")
class Qwen2_5_0_5B(PretrainedQwen):
    model_id = "Qwen/Qwen2.5-0.5B-Instruct"


@register("llm", "qwen2_5_3b")
class Qwen2_5_3B(PretrainedQwen):
    model_id = "Qwen/Qwen2.5-3B-Instruct"


@register("llm", "qwen2_tiny")
class Qwen2Tiny(QwenBackbone):
    """A few-layer Qwen2 with random weights and Qwen2.5's real tokenizer, for CPUs and tests.

    Embeddings are tied: with 151,936 rows they are most of the parameters and of the cost; ``vocab: trimmed`` keeps
    only the rows of the ids the prompt and the OR-C2P answers can produce (``trimmed_vocab.py``).
    """

    def __init__(
        self,
        *,
        hidden_size: int = 128,
        num_layers: int = 4,
        num_heads: int = 4,
        num_kv_heads: int = 2,
        intermediate_size: int = 512,
        cache_dir: str | None = None,
        lora: Mapping[str, Any] | None = None,
        seed: int | None = None,
        dtype: str | None = None,
        questions: Sequence[str] | Mapping[str, str] | None = None,
        system_prompt: str | None = None,
        instruction: str | None = None,
        padding_side: str = "right",
        head_dtype: str = "auto",
        head_skip_below: float = 0.0,
        bridge_positions: str = "attended",
        vocab: str = "full",
        prompt_layout: str = "paper",
    ) -> None:
        from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

        if hidden_size % num_heads or num_heads % num_kv_heads:
            raise ValueError(
                f"qwen2_tiny: hidden_size {hidden_size} must divide by num_heads {num_heads}, "
                f"and num_heads by num_kv_heads {num_kv_heads}"
            )
        config = qwen2_config(
            hidden_size=hidden_size,
            intermediate_size=intermediate_size,
            num_hidden_layers=num_layers,
            num_attention_heads=num_heads,
            num_key_value_heads=num_kv_heads,
            tie_word_embeddings=True,
        )
        super().__init__(
            model=_random_model(config, dtype, seed),
            tokenizer=build_qwen2_5_tokenizer(cache_dir),
            pretrained=False,
            lora=lora,
            questions=questions,
            system_prompt=system_prompt,
            instruction=instruction,
            padding_side=padding_side,
            head_dtype=head_dtype,
            head_skip_below=head_skip_below,
            bridge_positions=bridge_positions,
            vocab=vocab,
            prompt_layout=prompt_layout,
        )
