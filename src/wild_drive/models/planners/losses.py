"""Pure, masked trajectory distances and the winner-takes-all pieces the planners' losses share.

Shapes: trajs (B, M, T, 2), target (B, T, 2), mask (B, T) bool (False beyond the sequence end).
A sample without any valid step contributes nothing; a batch without any gives a zero loss that
still depends on the prediction (so ``backward`` works).
"""

from __future__ import annotations

import torch


def pointwise_distance(trajs: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(B, M, T, 2), (B, T, 2) -> (B, M, T) Euclidean distance per step."""
    return torch.linalg.vector_norm(trajs - target[:, None], dim=-1)


def masked_mean(values: torch.Tensor, mask: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Mean over ``dim`` of ``values`` where ``mask`` (broadcast) is True; 0 where nothing is valid."""
    weight = mask.to(values.dtype).expand_as(values)
    return (values * weight).sum(dim) / weight.sum(dim).clamp(min=1.0)


def average_displacement(trajs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, M) mean over valid steps of the distance of each mode to the target."""
    return masked_mean(pointwise_distance(trajs, target), mask[:, None, :])


def squared_error(trajs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, M) mean over valid steps of the squared distance (the paper's L2 waypoint loss)."""
    return masked_mean(pointwise_distance(trajs, target).square(), mask[:, None, :])


def last_valid_index(mask: torch.Tensor) -> torch.Tensor:
    """(B, T) bool -> (B,) index of the last True step (0 for a row without any)."""
    steps = torch.arange(mask.shape[-1], device=mask.device)
    return torch.where(mask, steps, torch.zeros_like(steps)).amax(dim=-1)


def select_mode(trajs: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, M, T, 2), (B,) -> (B, T, 2) the chosen mode of every sample."""
    return trajs[torch.arange(trajs.shape[0], device=trajs.device), index]


def mean_over_valid(per_sample: torch.Tensor, mask: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
    """Mean of a (B,) loss over samples with at least one valid step; ``anchor`` keeps the graph if none."""
    valid = mask.any(dim=-1)
    if not bool(valid.any()):
        return anchor.sum() * 0.0
    return per_sample[valid].mean()


def winner_takes_all(
    pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, classification_weight: float = 1.0
) -> torch.Tensor:
    """Squared-L2 regression of the mode closest to the target (by average displacement) + mode CE."""
    trajs, logits = pred["trajs"], pred["logits"]
    winner = average_displacement(trajs, target, mask).argmin(dim=-1)  # (B,)
    regression = squared_error(trajs, target, mask)[torch.arange(trajs.shape[0], device=trajs.device), winner]
    classification = torch.nn.functional.cross_entropy(logits, winner, reduction="none")  # (B,)
    return mean_over_valid(regression + classification_weight * classification, mask, trajs)
