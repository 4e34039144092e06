"""``attention_pool``: one learned query per slot pools the tokens (masked softmax), a linear layer per slot classifies.

With ``task_aligned`` and a bridge that says which task each token serves (``BridgeOutput.token_task``,
the MoRo-Former), slot s pools only the tokens of its own task (``terrain`` from the terrain task's
tokens, ...), so the loss reaches the task queries that should carry it instead of being met by global
features from another task's tokens. Without ``token_task`` every slot pools every token.

With ``positions`` the head adds an embedding of each token's place (Fourier features of its grid cell and
its modality, ``SceneFeatures.token_positions``) before pooling, so a slot can depend on where something is
(the obstacle's direction and distance, the free space's side): encoder tokens of a CNN carry what they see
but not where (translation equivariance), and a pooled average of them cannot say left from right.

A slot head is an auxiliary loss or a probe: it writes nothing into what the LLM reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

from wild_drive.batch import SLOTS, TASKS
from wild_drive.models.bridges.layers import fourier_features, fourier_frequencies
from wild_drive.models.heads.base import SlotHead
from wild_drive.registry import register


@register("slot_head", "attention_pool")
class AttentionPoolSlotHead(SlotHead):
    def __init__(
        self,
        *,
        in_dim: int,
        vocab: Mapping[str, Sequence[str]] | None = None,
        task_aligned: bool = False,
        positions: bool = False,
        frequencies: int = 6,
    ) -> None:
        super().__init__()
        from wild_drive.build.qa import default_spec

        spec = default_spec()
        if vocab is None:
            vocab = spec.vocab
        missing = [slot for slot in SLOTS if slot not in vocab]
        if missing:
            raise ValueError(f"attention_pool: the vocabulary has no entry for slots {missing}")
        self.vocab = {slot: tuple(vocab[slot]) for slot in SLOTS}
        self.norm = nn.LayerNorm(in_dim)
        self.queries = nn.Parameter(torch.randn(len(SLOTS), in_dim) * in_dim**-0.5)  # (S, C)
        self.classifiers = nn.ModuleList(nn.Linear(in_dim, len(self.vocab[slot])) for slot in SLOTS)
        self.task_aligned = bool(task_aligned)
        slot_task = [next(TASKS.index(t) for t in TASKS if slot in spec.task_slots(t)) for slot in SLOTS]
        self.register_buffer("slot_task", torch.tensor(slot_task), persistent=False)  # (S,) task of each slot
        self.position = None
        if positions:
            self.register_buffer("freqs", fourier_frequencies(frequencies), persistent=False)
            self.position = nn.Linear(4 * frequencies + 1, in_dim)  # Fourier features of (row, col) + modality
        self.sizes = [len(self.vocab[slot]) for slot in SLOTS]  # values per slot

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        token_task: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
    ) -> list[torch.Tensor]:
        x = self.norm(tokens)  # (B, N, C)
        if self.position is not None:
            if positions is None:
                raise ValueError("attention_pool: built with positions=true but called without token positions")
            places = torch.cat((fourier_features(positions[:, :2], self.freqs), positions[:, 2:]), dim=1)  # (N, 4F + 1)
            x = x + self.position(places.to(x.dtype))[None]
        scores = torch.einsum("bnc,sc->bsn", x, self.queries.to(x.dtype))  # (B, S, N)
        allowed = mask.bool()[:, None]  # (B, 1, N)
        if self.task_aligned and token_task is not None:
            allowed = allowed & (
                token_task.to(self.slot_task.device)[None, None] == self.slot_task[None, :, None]
            )  # (B, S, N)
        scores = scores.masked_fill(~allowed, float("-inf"))
        weights = scores.softmax(-1).nan_to_num(0.0)  # a sample without valid tokens pools nothing
        return self.classify(weights, x, tokens)

    def classify(self, weights: torch.Tensor, normed: torch.Tensor, tokens: torch.Tensor) -> list[torch.Tensor]:
        """Per-slot logits from the pooling weights (B, S, N), the normalised (B, N, C) and the given tokens."""
        pooled = torch.einsum("bsn,bnc->bsc", weights, normed)  # (B, S, C)
        return [head(pooled[:, i]) for i, head in enumerate(self.classifiers)]  # S x (B, |vocab_s|)
