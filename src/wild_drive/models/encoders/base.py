"""Encoder contracts (paper section III-A).

Camera: ``image (B, 3, H, W)`` in [0, 1] -> ``F_c (B, H_c, W_c, D)``.
LiDAR:  ``points (B, N, 4)`` vehicle frame + ``points_mask (B, N)`` -> BEV ``F_l (B, H_l, W_l, D)``.
Both expose what the bridges need to map token indices to grid coordinates and 3D points onto grids.

Grid coordinates (both modalities): continuous (row, col) in cell units with the *centre* of cell
(i, j) at (i, j). So a pixel (u, v) is at (v / stride - 0.5, u / stride - 0.5) of the camera grid and
a vehicle-frame point (x, y) at ((y - y_min) / bev_cell - 0.5, (x - x_min) / bev_cell - 0.5) of the BEV
grid (rows run forward along Y, columns to the right along X).
"""

from __future__ import annotations

import torch
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class CameraEncoder(nn.Module):
    """Base class of the ``camera_encoder`` kind.

    ``out_dim`` is D; ``stride`` is the number of input pixels per feature cell, so a pixel (u, v)
    falls in cell (v / stride, u / stride) of the (H_c, W_c) grid.
    """

    out_dim: int
    stride: int
    frozen: bool = False

    def forward(self, image: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def trainable_parameters(self) -> list[nn.Parameter]:
        """What phase 1 trains of this encoder: all of it; a frozen pretrained encoder returns its own new layers."""
        return list(self.parameters())

    def grid_shape(self, height: int, width: int) -> tuple[int, int]:
        """(H_c, W_c) for an input of ``height`` x ``width`` pixels (inputs are padded up to the stride)."""
        return -(-height // self.stride), -(-width // self.stride)

    def pixel_to_grid(self, uv: torch.Tensor) -> torch.Tensor:
        """Pixel coordinates ``(..., 2)`` [u, v] -> continuous grid coordinates ``(..., 2)`` [row, col]."""
        return torch.stack((uv[..., 1], uv[..., 0]), dim=-1) / self.stride - 0.5


class LidarEncoder(nn.Module):
    """Base class of the ``lidar_encoder`` kind.

    ``point_cloud_range`` is (x_min, y_min, z_min, x_max, y_max, z_max) metres in the vehicle frame;
    ``bev_cell`` is the metres per BEV feature cell; ``metric_to_bev`` maps vehicle-frame [x, y] to
    continuous (row, col) coordinates of the (H_l, W_l) grid.
    """

    out_dim: int
    point_cloud_range: tuple[float, float, float, float, float, float]
    bev_cell: float
    bev_shape: tuple[int, int]  # (H_l, W_l)

    def forward(self, points: torch.Tensor, points_mask: torch.Tensor) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError

    def metric_to_bev(self, xy: torch.Tensor) -> torch.Tensor:
        """Vehicle-frame ``(..., 2)`` [x, y] metres -> continuous BEV grid ``(..., 2)`` [row, col]."""
        return metric_to_bev(xy, self.point_cloud_range, self.bev_cell)


def metric_to_bev(xy: torch.Tensor, point_cloud_range, bev_cell: float) -> torch.Tensor:
    """Pure form of :meth:`LidarEncoder.metric_to_bev` (cell centres at integer coordinates)."""
    x_min, y_min = float(point_cloud_range[0]), float(point_cloud_range[1])
    row = (xy[..., 1] - y_min) / bev_cell - 0.5
    col = (xy[..., 0] - x_min) / bev_cell - 0.5
    return torch.stack((row, col), dim=-1)


def bev_to_metric(rows_cols: torch.Tensor, point_cloud_range, bev_cell: float) -> torch.Tensor:
    """Inverse of :func:`metric_to_bev`: BEV grid ``(..., 2)`` [row, col] -> vehicle-frame ``(..., 2)`` [x, y] metres."""
    x = float(point_cloud_range[0]) + (rows_cols[..., 1] + 0.5) * bev_cell
    y = float(point_cloud_range[1]) + (rows_cols[..., 0] + 0.5) * bev_cell
    return torch.stack((x, y), dim=-1)


def bev_index_to_metric(
    index: torch.Tensor, grid: tuple[int, int], point_cloud_range, bev_cell: float, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """Flat row-major BEV cell indices ``(...)`` -> their centres ``(..., 2)`` [x, y] metres."""
    cols = grid[1]
    cell = torch.stack((torch.div(index, cols, rounding_mode="floor"), index % cols), dim=-1)  # (..., 2) [row, col]
    return bev_to_metric(cell.to(dtype), point_cloud_range, bev_cell)


def normalize_imagenet(image: torch.Tensor) -> torch.Tensor:
    """``(B, 3, H, W)`` in [0, 1] -> ImageNet-normalised."""
    mean = image.new_tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = image.new_tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (image - mean) / std


def pad_to_multiple(image: torch.Tensor, multiple: int) -> torch.Tensor:
    """Zero-pad bottom/right so H and W are multiples of ``multiple`` (pixel coordinates unchanged)."""
    height, width = image.shape[-2:]
    pad_h, pad_w = (-height) % multiple, (-width) % multiple
    if pad_h or pad_w:
        image = nn.functional.pad(image, (0, pad_w, 0, pad_h))
    return image


def check_image(image: torch.Tensor, who: str) -> None:
    if image.dim() != 4 or image.shape[1] != 3:
        raise ValueError(f"{who}: image must be (B, 3, H, W), got {tuple(image.shape)}")
