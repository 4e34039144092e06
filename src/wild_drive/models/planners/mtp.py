"""MTP (Cui et al. 2019) with the loss of nuScenes' devkit (``prediction/models/mtp.py``), vectorised.

Best mode: among the modes whose end point is within ``angle_threshold_degrees`` of the ground
truth's end point (angle at the ego origin), the one with the smallest average displacement; when
no mode qualifies, a random mode (nuScenes) or the smallest-angle one (``no_candidate: nearest``).
Loss per sample: CE(best) + ``regression_weight`` * smooth-L1(best mode, target); mean over samples.
The end point is the last valid horizon of each sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from wild_drive.batch import HORIZONS_S
from wild_drive.models.planners.base import Planner, check_context, context_mlp
from wild_drive.models.planners.losses import (
    average_displacement,
    last_valid_index,
    masked_mean,
    mean_over_valid,
    select_mode,
)
from wild_drive.registry import register


def end_point_angles(trajs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, M) degrees between each mode's and the target's point at the last valid step.

    As nuScenes' ``_angle_between``: 0 when either point is at the origin, 180 kept just below 180.
    """
    last = last_valid_index(mask)  # (B,)
    rows = torch.arange(trajs.shape[0], device=trajs.device)
    mode_end = trajs[rows, :, last]  # (B, M, 2)
    target_end = target[rows, last][:, None]  # (B, 1, 2)
    norms = torch.linalg.vector_norm(mode_end, dim=-1) * torch.linalg.vector_norm(target_end, dim=-1)
    cosine = ((mode_end * target_end).sum(-1) / norms.clamp(min=1e-12)).clamp(-1.0, 1.0)
    angle = torch.rad2deg(torch.arccos(cosine))
    angle = torch.where(angle >= 180.0, angle - 1e-5, angle)
    return torch.where(norms.abs() < 1e-9, torch.zeros_like(angle), angle)


def mtp_best_mode(
    trajs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, *, angle_threshold_degrees: float, no_candidate: str
) -> torch.Tensor:
    """(B,) the mode nuScenes' MTP loss trains on."""
    angles = end_point_angles(trajs, target, mask)  # (B, M)
    distance = average_displacement(trajs, target, mask)  # (B, M)
    candidate = angles <= angle_threshold_degrees
    best = torch.where(candidate, distance, torch.full_like(distance, math.inf)).argmin(dim=-1)
    if no_candidate == "random":
        fallback = torch.randint(trajs.shape[1], best.shape, device=best.device)
    else:
        fallback = angles.argmin(dim=-1)
    return torch.where(candidate.any(dim=-1), best, fallback)


def mtp_loss(
    pred: dict[str, torch.Tensor],
    target: torch.Tensor,
    mask: torch.Tensor,
    *,
    angle_threshold_degrees: float = 5.0,
    regression_weight: float = 1.0,
    no_candidate: str = "random",
) -> torch.Tensor:
    trajs, logits = pred["trajs"], pred["logits"]
    with torch.no_grad():
        best = mtp_best_mode(
            trajs, target, mask, angle_threshold_degrees=angle_threshold_degrees, no_candidate=no_candidate
        )
    error = F.smooth_l1_loss(select_mode(trajs, best), target, reduction="none")  # (B, T, 2)
    regression = masked_mean(error.flatten(1), mask.repeat_interleave(2, dim=-1))  # (B,) mean over valid coords
    classification = F.cross_entropy(logits, best, reduction="none")  # (B,)
    return mean_over_valid(classification + regression_weight * regression, mask, trajs)


@register("planner", "mtp")
class MTPPlanner(Planner):
    """Context -> MLP -> M trajectories (T x 2 each) and M scores, in one linear layer as MTP does."""

    def __init__(
        self,
        *,
        context_dim: int,
        horizons: Sequence[float] = HORIZONS_S,
        num_modes: int = 3,
        hidden_dim: int = 256,
        angle_threshold_degrees: float = 5.0,
        regression_weight: float = 1.0,
        no_candidate: str = "random",
        dropout: float = 0.0,
    ) -> None:
        super().__init__(context_dim=context_dim, horizons=horizons, num_modes=num_modes)
        if no_candidate not in ("random", "nearest"):
            raise ValueError(f"mtp.no_candidate must be 'random' or 'nearest', got {no_candidate!r}")
        self.angle_threshold_degrees = float(angle_threshold_degrees)
        self.regression_weight = float(regression_weight)
        self.no_candidate = no_candidate
        steps = len(self.horizons)
        self.head = nn.Sequential(
            context_mlp(context_dim, hidden_dim, hidden_dim, dropout=dropout),
            nn.GELU(),
            nn.Linear(hidden_dim, num_modes * (steps * 2 + 1)),
        )

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:
        check_context(self, context)
        batch, modes, steps = context.shape[0], self.num_modes, len(self.horizons)
        out = self.head(context)  # (B, M*(T*2 + 1))
        trajs = out[:, : modes * steps * 2].reshape(batch, modes, steps, 2)
        return {"trajs": trajs, "logits": out[:, modes * steps * 2 :]}  # logits (B, M)

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return mtp_loss(
            pred,
            target,
            mask,
            angle_threshold_degrees=self.angle_threshold_degrees,
            regression_weight=self.regression_weight,
            no_candidate=self.no_candidate,
        )
