"""MultiPath (Chai et al. 2019): K-means anchors, anchor classification and per-anchor residuals.

Loss: cross-entropy to the anchor closest to the ground truth (mean pointwise distance over the
valid steps) plus the squared error of that anchor's refined trajectory (anchor + residual), i.e.
MultiPath's Gaussian negative log-likelihood with a fixed unit variance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from wild_drive.batch import HORIZONS_S
from wild_drive.models.planners.base import Planner, check_context, context_mlp
from wild_drive.models.planners.losses import average_displacement, mean_over_valid, squared_error
from wild_drive.models.planners.trajectory_set import load_trajectory_set
from wild_drive.registry import register


def anchor_loss(
    pred: dict[str, torch.Tensor],
    anchors: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    *,
    regression_weight: float = 1.0,
) -> torch.Tensor:
    batch = target.shape[0]
    closest = average_displacement(anchors[None].expand(batch, -1, -1, -1), target, mask).argmin(dim=-1)  # (B,)
    rows = torch.arange(batch, device=target.device)
    regression = squared_error(pred["trajs"], target, mask)[rows, closest]  # (B,)
    classification = F.cross_entropy(pred["logits"], closest, reduction="none")
    return mean_over_valid(classification + regression_weight * regression, mask, pred["trajs"])


@register("planner", "multipath")
class MultiPathPlanner(Planner):
    def __init__(
        self,
        *,
        context_dim: int,
        anchors: Any,
        horizons: Sequence[float] = HORIZONS_S,
        hidden_dim: int = 256,
        regression_weight: float = 1.0,
        dropout: float = 0.0,
    ) -> None:
        anchor_set = load_trajectory_set(anchors, num_steps=len(tuple(horizons)), argument="multipath.anchors")
        super().__init__(context_dim=context_dim, horizons=horizons, num_modes=anchor_set.shape[0])
        self.regression_weight = float(regression_weight)
        self.register_buffer("anchors", anchor_set)  # (K, T, 2)
        steps = len(self.horizons)
        self.trunk = context_mlp(context_dim, hidden_dim, hidden_dim, dropout=dropout)
        self.head = nn.Linear(hidden_dim, self.num_modes * (steps * 2 + 1))
        nn.init.zeros_(self.head.weight)  # start at the anchors
        nn.init.zeros_(self.head.bias)

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:
        check_context(self, context)
        batch, modes, steps = context.shape[0], self.num_modes, len(self.horizons)
        out = self.head(F.gelu(self.trunk(context)))  # (B, K*(T*2 + 1))
        residuals = out[:, : modes * steps * 2].reshape(batch, modes, steps, 2)
        return {"trajs": self.anchors + residuals, "logits": out[:, modes * steps * 2 :]}

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return anchor_loss(pred, self.anchors, target, mask, regression_weight=self.regression_weight)
