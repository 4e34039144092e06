"""``slot_head`` contract: per-slot class logits from a token sequence, and their cross-entropy.

A slot head reads a token sequence (``slot_head``: the bridge's output, what the LLM reads;
``scene_slot_head``: the fused encoder tokens) and predicts the canonical value of
every caption slot (``wild_drive.batch.SLOTS``) over the benchmark's closed vocabularies
(``conf/benchmark/orc2p.yaml``). Its loss ``L_slots`` is an optional auxiliary term of phase 1: it
gives the encoders and the bridge a direct signal where the LLM's text loss alone reaches them too
weakly (a randomly initialised LLM, the CPU default). Experiments of the paper leave it off.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from wild_drive.batch import SLOTS


def slot_targets(labels: Sequence[Mapping[str, str]], vocab: Mapping[str, Sequence[str]]) -> torch.Tensor:
    """``(B, len(SLOTS))`` long class indices; a value outside its slot's vocabulary is an error."""
    rows = []
    for i, sample in enumerate(labels):
        row = []
        for slot in SLOTS:
            value = sample.get(slot)
            if value not in vocab[slot]:
                raise ValueError(
                    f"sample {i}: slot {slot!r} has value {value!r}, not in its vocabulary {list(vocab[slot])}"
                )
            row.append(list(vocab[slot]).index(value))
        rows.append(row)
    return torch.tensor(rows, dtype=torch.long).reshape(len(labels), len(SLOTS))


class SlotHead(nn.Module):
    """Base class of the ``slot_head`` kind: ``forward(tokens (B, N, C), mask (B, N), token_task (N,) | None,
    positions (N, 3) | None)`` -> logits per slot. ``token_task`` (a task-grouped bridge's
    ``BridgeOutput.token_task``) lets a head read each slot from its own task's tokens; ``positions``
    (``SceneFeatures.token_positions``: grid [row, col] in [0, 1] and modality) say where each encoder token lies."""

    vocab: dict[str, tuple[str, ...]]

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        token_task: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
    ) -> list[torch.Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        labels: Sequence[Mapping[str, str]],
        token_task: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Mean over slots of the cross-entropy against the canonical labels."""
        return self.loss_from_logits(self(tokens, mask, token_task, positions), labels)

    def loss_from_logits(self, logits: Sequence[torch.Tensor], labels: Sequence[Mapping[str, str]]) -> torch.Tensor:
        """:meth:`loss` of logits already computed (S x ``(B, |vocab_s|)``)."""
        targets = slot_targets(labels, self.vocab).to(logits[0].device)  # (B, S)
        return torch.stack([F.cross_entropy(z.float(), targets[:, i]) for i, z in enumerate(logits)]).mean()

    @torch.no_grad()
    def predict(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        token_task: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
    ) -> list[dict[str, str]]:
        """Canonical value per slot for each sample (diagnostics)."""
        return self.predict_from_logits(self(tokens, mask, token_task, positions))

    def predict_from_logits(self, logits: Sequence[torch.Tensor]) -> list[dict[str, str]]:
        """:meth:`predict` of logits already computed (S x ``(B, |vocab_s|)``): each slot's argmax value."""
        choice = torch.stack([z.argmax(-1) for z in logits], dim=1).tolist()  # (B, S)
        return [{slot: self.vocab[slot][k] for slot, k in zip(SLOTS, row)} for row in choice]
