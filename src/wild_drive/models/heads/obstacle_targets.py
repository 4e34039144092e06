"""Obstacle-location targets on the LiDAR BEV grid, and their decoding (pure functions).

A frame's target is a distribution over the ``H * W`` BEV cells plus one "no obstacle" entry: a Gaussian of
``sigma`` cells around the labelled obstacle's cell, normalised; all mass on the last entry when there is no
obstacle (NaN location) or it lies outside the grid. A frame's role target (:func:`role_targets`) gives each cell
the role of the obstacles whose centres fall in it (0 for none).
"""

from __future__ import annotations

import torch

from wild_drive.models.encoders.base import bev_index_to_metric, metric_to_bev


def location_targets(
    xy: torch.Tensor, point_cloud_range, bev_cell: float, grid: tuple[int, int], sigma: float
) -> torch.Tensor:
    """``(B, 2)`` vehicle-frame x, y (NaN: no obstacle) -> ``(B, H * W + 1)`` soft targets (rows sum to 1)."""
    rows, cols = grid
    centre = metric_to_bev(xy.float(), point_cloud_range, bev_cell)  # (B, 2) [row, col]
    inside = (
        torch.isfinite(centre).all(-1)
        & (centre[:, 0] >= -0.5)
        & (centre[:, 0] < rows - 0.5)
        & (centre[:, 1] >= -0.5)
        & (centre[:, 1] < cols - 0.5)
    )  # (B,)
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


def object_cells(
    roles: torch.Tensor, point_cloud_range, bev_cell: float, grid: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, K, 3)`` rows x, y, role code (0 pads) -> the flat BEV cell of each row's centre ``(B, K)`` long (clamped
    onto the grid) and whether the row is an obstacle whose centre lies on the grid ``(B, K)`` bool."""
    rows, cols = grid
    cell = metric_to_bev(roles[..., :2].float(), point_cloud_range, bev_cell).round().long()  # (B, K, 2) [row, col]
    on_grid = (
        (roles[..., 2].round() > 0)
        & (cell[..., 0] >= 0)
        & (cell[..., 0] < rows)
        & (cell[..., 1] >= 0)
        & (cell[..., 1] < cols)
    )
    return (cell[..., 0] * cols + cell[..., 1]).clamp(0, rows * cols - 1), on_grid


def role_targets(roles: torch.Tensor, point_cloud_range, bev_cell: float, grid: tuple[int, int]) -> torch.Tensor:
    """``(B, K, 3)`` rows x, y, role code (1 corridor, 2 beside, 3 off; 0 pads) -> ``(B, H * W)`` long: the role of
    the obstacle whose centre lies in each cell, 0 where none does; where several share a cell the lowest non-zero
    code wins (one that counts over one that does not). Centres outside the grid mark nothing."""
    index, on_grid = object_cells(roles, point_cloud_range, bev_cell, grid)  # (B, K), (B, K)
    code = roles[..., 2].round().long()  # (B, K)
    rank = torch.where(on_grid, 4 - code, torch.zeros_like(code))  # corridor 3, beside 2, off 1; 0 marks nothing
    best = torch.zeros(roles.shape[0], grid[0] * grid[1], dtype=torch.long, device=roles.device)
    best = best.scatter_reduce(1, index, rank, "amax")
    return torch.where(best > 0, 4 - best, torch.zeros_like(best))  # (B, H * W)
