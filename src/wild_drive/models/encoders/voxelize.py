"""Vectorised voxelisation in torch (no spconv / CUDA-only op): points -> voxel-grouped points.

A pure function over the whole batch at once. The result is *flat*: the kept points ``(P, C)`` with
the index of their voxel, instead of a padded ``(V, T, C)`` tensor, so the VFE layers run on real
points only and pool per voxel with ``scatter_reduce``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class Voxels:
    point_features: torch.Tensor  # (P, C) the kept points (x, y, z, intensity, ...)
    point_voxel: torch.Tensor  # (P,) long voxel index of each kept point
    coords: torch.Tensor  # (V, 4) long [batch, z, y, x] voxel index in the grid
    num_points: torch.Tensor  # (V,) long kept points per voxel (1..max_points_per_voxel)
    grid_size: tuple[int, int, int]  # (nx, ny, nz)

    @property
    def num_voxels(self) -> int:
        return int(self.coords.shape[0])


def check_grid(name: str, point_cloud_range, voxel_size) -> None:
    """A voxel grid's options, checked where an encoder is built: 6 range values and 3 voxel sizes."""
    if len(point_cloud_range) != 6 or len(voxel_size) != 3:
        raise ValueError(
            f"{name}: point_cloud_range needs 6 values and voxel_size 3, got {point_cloud_range}, {voxel_size}"
        )


def grid_size(point_cloud_range, voxel_size) -> tuple[int, int, int]:
    """(nx, ny, nz) voxels in the range (rounded: the range should be a multiple of the voxel size)."""
    sizes = []
    for axis in range(3):
        extent = float(point_cloud_range[axis + 3]) - float(point_cloud_range[axis])
        count = round(extent / float(voxel_size[axis]))
        if count <= 0:
            raise ValueError(
                f"voxelize: empty grid on axis {'xyz'[axis]}: range {point_cloud_range}, voxel {voxel_size}"
            )
        sizes.append(count)
    return sizes[0], sizes[1], sizes[2]


def voxelize(
    points: torch.Tensor,
    points_mask: torch.Tensor,
    *,
    point_cloud_range,
    voxel_size,
    max_points_per_voxel: int,
    max_voxels: int,
) -> Voxels:
    """Group the valid in-range points of ``points (B, N, C)`` into voxels.

    Per voxel at most ``max_points_per_voxel`` points are kept (the first in input order); per sample
    at most ``max_voxels`` voxels, the most populated first (sparse far voxels are dropped first).
    """
    if points.dim() != 3 or points.shape[-1] < 3:
        raise ValueError(f"voxelize: points must be (B, N, C>=3), got {tuple(points.shape)}")
    if points_mask.shape != points.shape[:2]:
        raise ValueError(
            f"voxelize: points_mask {tuple(points_mask.shape)} does not match points {tuple(points.shape[:2])}"
        )
    batch, num, _ = points.shape
    device = points.device
    nx, ny, nz = grid_size(point_cloud_range, voxel_size)
    low = points.new_tensor([float(v) for v in point_cloud_range[:3]])
    size = points.new_tensor([float(v) for v in voxel_size])
    index = torch.floor((points[..., :3] - low) / size).long()  # (B, N, 3) [ix, iy, iz]
    upper = torch.tensor([nx, ny, nz], device=device)
    valid = points_mask.bool() & (index >= 0).all(-1) & (index < upper).all(-1)

    sample = torch.arange(batch, device=device).unsqueeze(1).expand(batch, num)
    key = ((sample * nz + index[..., 2]) * ny + index[..., 1]) * nx + index[..., 0]  # (B, N)
    key, kept_points = key[valid], points[valid]  # (M,), (M, C)
    uniq, inverse, counts = torch.unique(key, return_inverse=True, return_counts=True)  # sorted by key
    voxel_sample = uniq // (nz * ny * nx)

    # Rank of each point inside its voxel (stable sort keeps input order).
    order = torch.argsort(inverse, stable=True)
    sorted_voxel = inverse[order]
    starts = torch.cumsum(counts, 0) - counts
    point_rank = torch.arange(order.numel(), device=device) - starts[sorted_voxel]

    # Rank of each voxel inside its sample, most populated first.
    priority = voxel_sample * (num + 1) + (num - counts)
    voxel_order = torch.argsort(priority, stable=True)
    first = torch.searchsorted(voxel_sample, torch.arange(batch, device=device))
    voxel_rank = torch.empty_like(voxel_order)
    voxel_rank[voxel_order] = torch.arange(voxel_order.numel(), device=device) - first[voxel_sample[voxel_order]]
    keep_voxel = voxel_rank < max_voxels

    keep_point = (point_rank < max_points_per_voxel) & keep_voxel[sorted_voxel]
    new_id = torch.cumsum(keep_voxel.long(), 0) - 1  # old voxel id -> compacted id
    point_voxel = new_id[sorted_voxel[keep_point]]
    point_features = kept_points[order[keep_point]]

    uniq = uniq[keep_voxel]
    x = uniq % nx
    y = (uniq // nx) % ny
    z = (uniq // (nx * ny)) % nz
    coords = torch.stack((voxel_sample[keep_voxel], z, y, x), dim=1)
    num_points = counts[keep_voxel].clamp(max=max_points_per_voxel)
    return Voxels(point_features, point_voxel, coords, num_points, (nx, ny, nz))
