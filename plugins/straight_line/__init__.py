"""Example plugin: a ``straight_line`` planner, the simplest learned baseline.

It predicts one mode: a speed ``v >= 0`` and a constant heading ``theta`` from the context, and
places the waypoints at ``v * t * (sin theta, cos theta)`` (X right, Y forward) for each horizon
``t``. It is a real, trainable planner (L2 on valid horizons) and shows what a plugin needs: one
module under ``plugins/`` that registers a class, and ``conf/planner/straight_line.yaml`` beside it,
selectable as ``planner=straight_line`` without touching the project's ``conf/``.
"""

from __future__ import annotations

import torch
from torch import nn

from wild_drive.models.planners.base import Planner
from wild_drive.registry import register


@register("planner", "straight_line")
class StraightLinePlanner(Planner):
    def __init__(self, *, context_dim: int, hidden_dim: int = 64, **kwargs) -> None:
        super().__init__(context_dim=context_dim, num_modes=1, **kwargs)
        self.head = nn.Sequential(nn.Linear(context_dim, hidden_dim), nn.GELU(), nn.Linear(hidden_dim, 2))
        self.register_buffer("times", torch.tensor(self.horizons), persistent=False)

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:
        speed_raw, theta = self.head(context).unbind(-1)  # (B,), (B,)
        speed = nn.functional.softplus(speed_raw)
        direction = torch.stack([torch.sin(theta), torch.cos(theta)], dim=-1)  # (B, 2)
        trajs = speed[:, None, None] * self.times[None, :, None] * direction[:, None, :]  # (B, T, 2)
        return {"trajs": trajs[:, None], "logits": context.new_zeros(context.shape[0], 1)}

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        error = (pred["trajs"][:, 0] - target).pow(2).sum(-1)  # (B, T)
        weights = mask.float()
        return (error * weights).sum() / weights.sum().clamp(min=1.0)
