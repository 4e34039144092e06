"""``lexical_pool``: the attention-pool slot head scored against the LLM's own word embeddings (not in the paper).

Slot s pools the tokens as ``attention_pool`` does (one learned query per slot), but it pools the tokens as given, not
normalised, and its logit for a value v is ``scale * cos(pooled_s, e(v))``, where ``e(v)`` is the mean of the LLM's
input embeddings of v's caption words (`` partially blocked``: the mean of `` partially`` and `` blocked``).
``L_slots`` then asks the bridge to write a slot's value into the tokens as the very word the caption answers with;
the LLM's embeddings are tied to its head, so answering is copying a scene token into the residual stream
rather than learning a map from an arbitrary code. The words come from the LLM of the model the head belongs to
(:meth:`bind_llm`, called by ``WildDrive``); the gradient reaches their embeddings unless ``detach_words``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from wild_drive.batch import SLOTS
from wild_drive.models.heads.attention_pool import AttentionPoolSlotHead
from wild_drive.registry import register


class _Words:
    """The LLM whose embeddings score the values, held outside the module tree (its weights are the LLM's)."""

    def __init__(self, llm: Any) -> None:
        self.llm = llm


def value_word_ids(tokenizer: Any, vocab: Mapping[str, Sequence[str]], underscore_as: str) -> list[list[int]]:
    """Token ids of every slot value as the caption writes it after ``": "`` (SLOTS order, then vocabulary order)."""
    words = [" " + value.replace("_", underscore_as) for slot in SLOTS for value in vocab[slot]]
    return [list(ids) for ids in tokenizer(words, add_special_tokens=False)["input_ids"]]


@register("slot_head", "lexical_pool")
class LexicalSlotHead(AttentionPoolSlotHead):
    def __init__(
        self,
        *,
        in_dim: int,
        vocab: Mapping[str, Sequence[str]] | None = None,
        task_aligned: bool = False,
        positions: bool = False,
        frequencies: int = 6,
        scale: float = 10.0,
        detach_words: bool = False,
    ) -> None:
        super().__init__(
            in_dim=in_dim, vocab=vocab, task_aligned=task_aligned, positions=positions, frequencies=frequencies
        )
        del self.classifiers  # the LLM's word embeddings score the values
        self.log_scale = nn.Parameter(torch.tensor(float(scale)).log())
        self.detach_words = bool(detach_words)
        self._words: _Words | None = None

    def bind_llm(self, llm: Any) -> None:
        """Read the values' words through ``llm`` (its ``tokenizer`` and ``embed``); WildDrive calls it once built."""
        from wild_drive.build.qa import default_spec

        if getattr(llm, "hidden_size", None) != self.norm.normalized_shape[0]:
            raise ValueError(
                f"lexical_pool: the head reads {self.norm.normalized_shape[0]}-wide tokens, the LLM's "
                f"embeddings are {getattr(llm, 'hidden_size', None)} wide"
            )
        ids = value_word_ids(llm.tokenizer, self.vocab, default_spec().underscore_as)
        width = max(len(i) for i in ids)
        table = torch.tensor([i + [i[0]] * (width - len(i)) for i in ids])  # (V_all, L), padded with a repeat
        valid = torch.tensor([[k < len(i) for k in range(width)] for i in ids], dtype=torch.float32)
        self.register_buffer("word_ids", table, persistent=False)
        self.register_buffer("word_valid", valid, persistent=False)
        self._words = _Words(llm)

    def word_vectors(self) -> torch.Tensor:
        """(V_all, C) mean input embedding of every value's words."""
        if self._words is None:
            raise RuntimeError(
                "lexical_pool needs the LLM's embeddings: the model calls bind_llm(llm) when it builds "
                "the head (slot_head=lexical_pool needs an experiment with an LLM)"
            )
        embeds = self._words.llm.embed(self.word_ids)  # (V_all, L, C)
        if self.detach_words:
            embeds = embeds.detach()
        valid = self.word_valid.to(embeds.dtype)
        return (embeds * valid[..., None]).sum(1) / valid.sum(1, keepdim=True)

    def classify(self, weights: torch.Tensor, normed: torch.Tensor, tokens: torch.Tensor) -> list[torch.Tensor]:
        pooled = torch.einsum(
            "bsn,bnc->bsc", weights, tokens.to(weights.dtype)
        )  # (B, S, C), the tokens as the LLM reads them
        words = F.normalize(self.word_vectors().to(pooled.dtype), dim=-1).split(self.sizes)  # S x (|vocab_s|, C)
        pooled = F.normalize(pooled, dim=-1)
        scale = self.log_scale.exp()
        return [scale * pooled[:, i] @ w.t() for i, w in enumerate(words)]  # S x (B, |vocab_s|)
