"""LLM backbone contract (paper section III-C): a stock Hugging Face causal LM fed through ``inputs_embeds``.

What the training code calls (every ``llm`` entry implements exactly this)::

    llm = registry.build("llm", cfg_llm)        # .hidden_size, .tokenizer, .plan_token_id, .pretrained
    out = llm(prefix_embeds, prefix_mask, answers)
    #   prefix_embeds (B, N, hidden) bridge tokens, prefix_mask (B, N) bool, answers list[str]
    out.loss          # scalar text cross-entropy over the answer tokens (mean per token)
    out.plan_state    # (B, hidden) ``s``: last hidden state at the planning token
    texts, plan_state = llm.generate(prefix_embeds, prefix_mask, max_new_tokens=64)  # greedy
    llm.trainable_parameters()  # what phase 1 trains

Sequence of one sample (chat template of Qwen2.5-Instruct)::

    <|im_start|>system ... <|im_end|> <|im_start|>user instruction <|vision_start|> [N bridge tokens]
    <|vision_end|> the five questions <|im_end|> <|im_start|>assistant\n  answer <|im_end|> <|plan|>

(``llm.prompt_layout=paper``; ``text_first`` moves the five questions before the instruction and the bridge tokens,
so only ``<|vision_end|> <|im_end|> <|im_start|>assistant\n`` follows them.)

Training feeds it whole (teacher forcing); ``s`` is read at ``<|plan|>``. Inference generates the
answer greedily, then feeds ``<|im_end|>`` (if the model did not stop by itself) and ``<|plan|>``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from wild_drive import weights


class MissingWeightsError(weights.MissingWeightsError):
    """A Qwen snapshot is not on this machine; the message names the path and the model id."""

    def __init__(self, *, model_id: str, path: str | None) -> None:
        where = f"no Hugging Face snapshot (config.json) at {path!r}" if path else "no weights_dir given"
        super().__init__(
            f"{where}, and {model_id!r} is not in the local Hugging Face cache. Download it on a machine "
            f"with internet (e.g. `huggingface-cli download {model_id} --local-dir <weights_dir>/"
            f"{model_id.split('/')[-1]}`) and copy it here, or point `llm.weights_dir` at the folder."
        )
        self.model_id = model_id
        self.path = path


@dataclass
class LLMOutput:
    loss: torch.Tensor  # () mean cross-entropy per answer token
    plan_state: torch.Tensor  # (B, hidden) hidden state at the planning token


class LLMBackbone(nn.Module):
    """Base class of the ``llm`` kind: owns the tokenizer, the model and the planning token."""

    hidden_size: int
    plan_token_id: int
    pretrained: bool  # False when the weights are random (tests, latency benchmarks)
    tokenizer: object

    def forward(
        self, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, answers: Sequence[str]
    ) -> LLMOutput:  # pragma: no cover - abstract
        raise NotImplementedError

    @torch.no_grad()
    def generate(
        self, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, max_new_tokens: int = 64
    ) -> tuple[list[str], torch.Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    def trainable_parameters(self) -> list[nn.Parameter]:
        """Parameters phase 1 optimises (those with ``requires_grad``)."""
        return [p for p in self.parameters() if p.requires_grad]
