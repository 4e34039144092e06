"""Masked trajectory metrics (paper section V-A): ADE / FDE of mode 0, minADE@k / minFDE@k, hit and miss rate at 2 m.

``pred`` is a planner's output ``{trajs: (B, M, T, 2), logits: (B, M)}``; mode 0 is the highest
scoring mode. ``target`` (B, T, 2), ``mask`` (B, T) bool (False beyond the sequence end). Each
metric returns ``(values (B,), valid (B,) bool)``; ``aggregate`` averages the valid values. Samples
without the needed valid step are not valid. Distances are Euclidean metres (the paper writes FDE
with a square, ``squared=True`` gives that).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from wild_drive.batch import HORIZONS_S

Metric = tuple[torch.Tensor, torch.Tensor]


def _distances(trajs: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(trajs - target[:, None], dim=-1)  # (B, M, T)


def top_modes(pred: dict[str, torch.Tensor], k: int) -> torch.Tensor:
    """(B, min(k, M), T, 2) the k highest-scoring modes, best first."""
    order = pred["logits"].argsort(dim=-1, descending=True)[:, :k]  # (B, k)
    rows = torch.arange(order.shape[0], device=order.device)[:, None]
    return pred["trajs"][rows, order]


def fde(pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, squared: bool = False) -> Metric:
    """Displacement of mode 0 at each sample's last valid horizon."""
    best = top_modes(pred, 1)  # (B, 1, T, 2)
    steps = torch.arange(mask.shape[-1], device=mask.device)
    last = torch.where(mask, steps, torch.zeros_like(steps)).amax(dim=-1)  # (B,)
    rows = torch.arange(mask.shape[0], device=mask.device)
    error = _distances(best, target)[rows, 0, last]
    return (error.square() if squared else error), mask.any(dim=-1)


def fde_at(
    pred: dict[str, torch.Tensor],
    target: torch.Tensor,
    mask: torch.Tensor,
    *,
    horizon: float = 10.0,
    horizons: Sequence[float] = HORIZONS_S,
    squared: bool = False,
) -> Metric:
    """Displacement of mode 0 at ``horizon`` seconds (valid only where that horizon is)."""
    horizons = tuple(float(h) for h in horizons)
    if float(horizon) not in horizons:
        raise ValueError(f"horizon {horizon} s is not one of the planner's horizons {horizons}")
    step = horizons.index(float(horizon))
    error = _distances(top_modes(pred, 1), target)[:, 0, step]
    return (error.square() if squared else error), mask[:, step]


def ade_at(
    pred: dict[str, torch.Tensor],
    target: torch.Tensor,
    mask: torch.Tensor,
    *,
    horizon: float = 10.0,
    horizons: Sequence[float] = HORIZONS_S,
) -> Metric:
    """Mean displacement of mode 0 over the steps up to ``horizon`` seconds (the waypoints are at ``horizons`` only),
    valid only where every one of those steps is."""
    horizons = tuple(float(h) for h in horizons)
    if float(horizon) not in horizons:
        raise ValueError(f"horizon {horizon} s is not one of the planner's horizons {horizons}")
    steps = horizons.index(float(horizon)) + 1
    error = _distances(top_modes(pred, 1), target)[:, 0, :steps]  # (B, steps)
    return error.mean(dim=-1), mask[:, :steps].all(dim=-1)


def min_fde(pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, k: int = 5) -> Metric:
    """Smallest displacement at the last valid step among the k highest-scoring modes."""
    steps = torch.arange(mask.shape[-1], device=mask.device)
    last = torch.where(mask, steps, torch.zeros_like(steps)).amax(dim=-1)  # (B,)
    distance = _distances(top_modes(pred, k), target)  # (B, k, T)
    final = distance.gather(-1, last[:, None, None].expand(-1, distance.shape[1], 1))[..., 0]  # (B, k)
    return final.amin(dim=-1), mask.any(dim=-1)


def min_ade(pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, k: int = 5) -> Metric:
    """Smallest average displacement over valid steps among the k highest-scoring modes."""
    distance = _distances(top_modes(pred, k), target)  # (B, k, T)
    weight = mask[:, None].to(distance.dtype)
    ade = (distance * weight).sum(-1) / weight.sum(-1).clamp(min=1.0)  # (B, k)
    return ade.amin(dim=-1), mask.any(dim=-1)


def hit_rate(
    pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, threshold: float = 2.0, k: int = 1
) -> Metric:
    """1 where one of the k best modes stays within ``threshold`` metres at every valid step (nuScenes)."""
    distance = _distances(top_modes(pred, k), target).masked_fill(~mask[:, None], 0.0)  # (B, k, T)
    hit = (distance.amax(dim=-1) <= threshold).any(dim=-1)
    return hit.to(distance.dtype), mask.any(dim=-1)


def miss_rate(
    pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor, *, threshold: float = 2.0, k: int = 1
) -> Metric:
    """1 where none of the k best modes stays within ``threshold`` metres at every valid step: 1 - :func:`hit_rate`."""
    hit, valid = hit_rate(pred, target, mask, threshold=threshold, k=k)
    return 1.0 - hit, valid


def aggregate(metric: Metric) -> float:
    """Mean over valid samples (NaN when none is valid)."""
    values, valid = metric
    return float(values[valid].mean()) if bool(valid.any()) else float("nan")
