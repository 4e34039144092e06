"""Obstacle-location targets on the LiDAR BEV grid, and their decoding (pure functions).

A frame's target is a distribution over the ``H * W`` BEV cells plus one "no obstacle" entry: a Gaussian of
``sigma`` cells around the labelled obstacle's cell, normalised; all mass on the last entry when there is no
obstacle (NaN location) or it lies outside the grid.
"""

from __future__ import annotations

import torch

from wild_drive.models.encoders.base import bev_index_to_metric, metric_to_bev


def location_targets(xy: torch.Tensor, point_cloud_range, bev_cell: float, grid: tuple[int, int],
                     sigma: float) -> torch.Tensor:
    """``(B, 2)`` vehicle-frame x, y (NaN: no obstacle) -> ``(B, H * W + 1)`` soft targets (rows sum to 1)."""
    rows, cols = grid
    centre = metric_to_bev(xy.float(), point_cloud_range, bev_cell)  # (B, 2) [row, col]
    inside = (torch.isfinite(centre).all(-1) & (centre[:, 0] >= -0.5) & (centre[:, 0] < rows - 0.5)
              & (centre[:, 1] >= -0.5) & (centre[:, 1] < cols - 0.5))  # (B,)
    r = torch.arange(rows, dtype=centre.dtype, device=xy.device)[:, None]
    c = torch.arange(cols, dtype=centre.dtype, device=xy.device)[None, :]
    safe = centre.nan_to_num(0.0)
    d2 = (r[None] - safe[:, 0, None, None]) ** 2 + (c[None] - safe[:, 1, None, None]) ** 2  # (B, H, W)
    weights = torch.exp(-d2 / (2 * float(sigma) ** 2)).flatten(1) * inside[:, None]  # (B, H * W)
    weights = weights / weights.sum(1, keepdim=True).clamp(min=1e-12)
    return torch.cat((weights, (~inside)[:, None].to(weights.dtype)), dim=1)


def decode_locations(logits: torch.Tensor, point_cloud_range, bev_cell: float, grid: tuple[int, int]) -> torch.Tensor:
    """``(B, H * W + 1)`` logits -> ``(B, 2)`` x, y of the argmax cell's centre, NaN where "no obstacle" wins."""
    rows, cols = grid
    index = logits.argmax(1)  # (B,)
    out = bev_index_to_metric(index, grid, point_cloud_range, bev_cell, logits.dtype)  # (B, 2)
    return torch.where((index == rows * cols)[:, None], torch.full_like(out, float("nan")), out)
