"""``attention_pool``: one learned query per slot pools the tokens (masked softmax), a linear layer per slot classifies."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

from wild_drive.batch import SLOTS
from wild_drive.models.heads.base import SlotHead
from wild_drive.registry import register


@register("slot_head", "attention_pool")
class AttentionPoolSlotHead(SlotHead):
    def __init__(self, *, in_dim: int, vocab: Mapping[str, Sequence[str]] | None = None) -> None:
        super().__init__()
        if vocab is None:
            from wild_drive.build.qa import default_spec

            vocab = default_spec().vocab
        missing = [slot for slot in SLOTS if slot not in vocab]
        if missing:
            raise ValueError(f"attention_pool: the vocabulary has no entry for slots {missing}")
        self.vocab = {slot: tuple(vocab[slot]) for slot in SLOTS}
        self.norm = nn.LayerNorm(in_dim)
        self.queries = nn.Parameter(torch.randn(len(SLOTS), in_dim) * in_dim ** -0.5)  # (S, C)
        self.classifiers = nn.ModuleList(nn.Linear(in_dim, len(self.vocab[slot])) for slot in SLOTS)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> list[torch.Tensor]:
        x = self.norm(tokens)  # (B, N, C)
        scores = torch.einsum("bnc,sc->bsn", x, self.queries.to(x.dtype))  # (B, S, N)
        scores = scores.masked_fill(~mask.bool()[:, None], float("-inf"))
        weights = scores.softmax(-1).nan_to_num(0.0)  # a sample without valid tokens pools nothing
        pooled = torch.einsum("bsn,bnc->bsc", weights, x)  # (B, S, C)
        return [head(pooled[:, i]) for i, head in enumerate(self.classifiers)]  # S x (B, |vocab_s|)
