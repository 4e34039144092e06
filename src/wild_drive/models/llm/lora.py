"""LoRA adapters through peft (paper: rank and alpha 16)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

DEFAULT_TARGET_MODULES = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")
LORA_KEYS = {"r", "alpha", "dropout", "target_modules"}


def apply_lora(model: Any, lora: Mapping[str, Any]) -> Any:
    """Freeze ``model`` and wrap it with LoRA adapters; ``lora`` keys: r, alpha, dropout, target_modules."""
    from peft import LoraConfig, get_peft_model

    unknown = set(lora) - LORA_KEYS
    if unknown:
        raise ValueError(f"llm.lora: unknown keys {sorted(unknown)}; allowed: {sorted(LORA_KEYS)}")
    config = LoraConfig(
        r=int(lora.get("r", 16)),
        lora_alpha=int(lora.get("alpha", 16)),
        lora_dropout=float(lora.get("dropout", 0.05)),
        target_modules=list(lora.get("target_modules") or DEFAULT_TARGET_MODULES),
        bias="none",
        task_type="CAUSAL_LM",
    )
    return get_peft_model(model, config)
