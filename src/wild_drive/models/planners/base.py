"""The planner contract: a context vector -> multimodal trajectories, and the planner's own loss.

pred = planner(context)               # context (B, C): the LLM planning token's state ``s``
                                      # or pooled encoder features (classical baselines)
pred["trajs"]   # (B, M, T, 2) ego-frame [x, y] metres at the horizons
pred["logits"]  # (B, M) mode scores (unnormalised)
loss = planner.loss(pred, target, mask)  # target (B, T, 2), mask (B, T) bool -> scalar
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from wild_drive.batch import HORIZONS_S


class Planner(nn.Module):
    """Base class of the ``planner`` registry kind."""

    def __init__(self, *, context_dim: int, horizons: Sequence[float] = HORIZONS_S, num_modes: int = 1) -> None:
        super().__init__()
        self.context_dim = int(context_dim)
        self.horizons = tuple(float(h) for h in horizons)
        self.num_modes = int(num_modes)

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError  # pragma: no cover - abstract

    @staticmethod
    def best_mode(pred: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, T, 2) trajectory of the highest-scoring mode (mode 0 of the paper's FDE protocol)."""
        index = pred["logits"].argmax(dim=-1)  # (B,)
        return pred["trajs"][torch.arange(index.shape[0], device=index.device), index]


def context_mlp(in_dim: int, hidden_dim: int, out_dim: int, *, dropout: float = 0.0) -> nn.Sequential:
    """Two linear layers with a GELU: the context -> latent map every planner starts with."""
    return nn.Sequential(
        nn.LayerNorm(in_dim),
        nn.Linear(in_dim, hidden_dim),
        nn.GELU(),
        nn.Dropout(dropout),
        nn.Linear(hidden_dim, out_dim),
    )


def check_context(planner: Planner, context: torch.Tensor) -> None:
    if context.dim() != 2 or context.shape[-1] != planner.context_dim:
        raise ValueError(
            f"{type(planner).__name__}: context must be (B, {planner.context_dim}), got {tuple(context.shape)}"
        )
