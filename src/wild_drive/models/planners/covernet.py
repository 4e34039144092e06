"""CoverNet (Phan-Minh et al. 2020): classification over a fixed trajectory set.

The set (K, T, 2) is built from the training split's futures (``trajectory_set.epsilon_cover``) and
given as an array or a ``.npy`` path. Loss (nuScenes' ``ConstantLatticeLoss``): cross-entropy to the
set member closest to the ground truth by mean pointwise distance over the valid steps. The logits
are a plain linear output (no ReLU, unlike the devkit's head).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F

from wild_drive.batch import HORIZONS_S
from wild_drive.models.planners.base import Planner, check_context, context_mlp
from wild_drive.models.planners.losses import average_displacement, mean_over_valid
from wild_drive.models.planners.trajectory_set import load_trajectory_set
from wild_drive.registry import register


def lattice_loss(logits: torch.Tensor, lattice: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """logits (B, K), lattice (K, T, 2), target (B, T, 2), mask (B, T) -> scalar CE to the closest member."""
    members = lattice[None].expand(target.shape[0], -1, -1, -1)  # (B, K, T, 2)
    closest = average_displacement(members, target, mask).argmin(dim=-1)  # (B,)
    return mean_over_valid(F.cross_entropy(logits, closest, reduction="none"), mask, logits)


@register("planner", "covernet")
class CoverNetPlanner(Planner):
    def __init__(
        self,
        *,
        context_dim: int,
        trajectory_set: Any,
        horizons: Sequence[float] = HORIZONS_S,
        hidden_dim: int = 256,
        dropout: float = 0.0,
    ) -> None:
        lattice = load_trajectory_set(
            trajectory_set, num_steps=len(tuple(horizons)), argument="covernet.trajectory_set"
        )
        super().__init__(context_dim=context_dim, horizons=horizons, num_modes=lattice.shape[0])
        self.register_buffer("lattice", lattice)  # (K, T, 2)
        self.head = context_mlp(context_dim, hidden_dim, self.num_modes, dropout=dropout)

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:
        check_context(self, context)
        trajs = self.lattice[None].expand(context.shape[0], -1, -1, -1)  # (B, K, T, 2)
        return {"trajs": trajs, "logits": self.head(context)}

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return lattice_loss(pred["logits"], self.lattice, target, mask)
