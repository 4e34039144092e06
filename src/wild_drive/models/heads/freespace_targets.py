"""Free-space targets on the encoders' grids, from the ``gt_image`` road mask (pure functions).

- camera: the road fraction of each camera cell (the mask averaged over the cell's pixels, padded as the encoders pad);
- LiDAR: the road fraction of the points that fall in each BEV cell and project into the image (each
  point takes the mask's value at its pixel); a cell without such a point has no target.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from wild_drive.models.encoders.base import metric_to_bev
from wild_drive.models.scene import project_to_pixels


def camera_cell_targets(freespace: torch.Tensor, grid: tuple[int, int], stride: float) -> torch.Tensor:
    """``(B, H, W)`` road fraction per pixel -> ``(B, H_c, W_c)`` per camera cell: cell (i, j) covers pixels
    ``[s i, s i + s) x [s j, s j + s)`` of the image zero-padded at the bottom / right (the encoders' padding)."""
    rows, cols = grid
    s = int(round(float(stride)))
    height, width = freespace.shape[-2:]
    padded = F.pad(freespace[:, None].float(), (0, max(0, cols * s - width), 0, max(0, rows * s - height)))
    return F.avg_pool2d(padded[..., : rows * s, : cols * s], kernel_size=s)[:, 0]


def bev_cell_targets(
    points: torch.Tensor,
    points_mask: torch.Tensor,
    freespace: torch.Tensor,
    cam_K: torch.Tensor,
    cam_RT: torch.Tensor,
    point_cloud_range,
    bev_cell: float,
    grid: tuple[int, int],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Points ``(B, N, >=3)`` (vehicle frame) with mask ``(B, N)`` and the mask ``(B, H, W)`` ->
    ``(B, H_l, W_l)`` road fraction and ``(B, H_l, W_l)`` bool, True where a cell has a target."""
    batch, height, width = freespace.shape
    rows, cols = grid
    uv, in_front = project_to_pixels(points[..., :3].float(), cam_K.float(), cam_RT.float())  # (B, N, 2), (B, N)
    u, v = uv[..., 0].floor().long(), uv[..., 1].floor().long()
    cell = (
        (metric_to_bev(points[..., :2].float(), point_cloud_range, bev_cell) + 0.5).floor().long()
    )  # (B, N, 2) [row, col]
    keep = (
        points_mask.bool()
        & in_front
        & (u >= 0)
        & (u < width)
        & (v >= 0)
        & (v < height)
        & (cell[..., 0] >= 0)
        & (cell[..., 0] < rows)
        & (cell[..., 1] >= 0)
        & (cell[..., 1] < cols)
    )
    b = torch.arange(batch, device=points.device)[:, None].expand_as(u)
    road = freespace[b, v.clamp(0, height - 1), u.clamp(0, width - 1)].float() * keep  # (B, N)
    flat = (b * rows + cell[..., 0].clamp(0, rows - 1)) * cols + cell[..., 1].clamp(0, cols - 1)  # (B, N)
    total = road.new_zeros(batch * rows * cols).index_add_(0, flat.reshape(-1), road.reshape(-1))
    count = road.new_zeros(batch * rows * cols).index_add_(0, flat.reshape(-1), keep.float().reshape(-1))
    counted = count > 0
    fraction = torch.where(counted, total / count.clamp(min=1), torch.zeros_like(total))
    return fraction.reshape(batch, rows, cols), counted.reshape(batch, rows, cols)
