"""``voxelnet``: VoxelNet-style LiDAR encoder (paper III-A) that runs on a CPU (the tiny rows; the paper-size one,
VoxelNet as its paper builds it, is ``voxelnet_3d``).

points -> :func:`voxelize` -> VFE layers (point-wise linear + per-voxel max, VoxelNet's "VFE") ->
middle block collapsing height (a learned height embedding + per-pillar max: a sparse, CPU-cheap
stand-in for VoxelNet's 3D convolutions along Z) -> dense BEV ``(B, C, ny, nx)`` -> a strided 2D CNN
-> ``F_l (B, H_l, W_l, D)``.

Downsampling uses 2x2 stride-2 convolutions (each followed by a 3x3 conv), so output cell (i, j)
covers exactly the fine cells [s*i, s*i + s) and the grid convention of ``encoders.base`` holds with
``bev_cell = voxel_size * bev_stride``.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from wild_drive.models.encoders.base import LidarEncoder
from wild_drive.models.encoders.voxelize import Voxels, check_grid, grid_size, voxelize
from wild_drive.models.precision import resolve_compute_dtype
from wild_drive.registry import register


class VFELayer(nn.Module):
    """Point-wise Linear-BN-ReLU, then concatenation of each point's feature with its voxel's max."""

    def __init__(self, *, in_dim: int, out_dim: int) -> None:
        super().__init__()
        if out_dim % 2:
            raise ValueError(f"VFELayer: out_dim must be even (half point-wise, half voxel-wise), got {out_dim}")
        self.linear = nn.Linear(in_dim, out_dim // 2, bias=False)
        self.norm = nn.BatchNorm1d(out_dim // 2)

    def forward(self, features: torch.Tensor, point_voxel: torch.Tensor, num_voxels: int) -> torch.Tensor:
        point = torch.relu(self.norm(self.linear(features)))  # (P, C/2)
        pooled = scatter_max(point, point_voxel, num_voxels)  # (V, C/2)
        return torch.cat((point, pooled[point_voxel]), dim=1)  # (P, C)


class _ScatterMax(torch.autograd.Function):
    """``scatter_reduce(amax)`` whose backward is one gather and one comparison: the gradient of a group's max
    goes to the values equal to it. torch's own backward splits it evenly among ties (counting them with a
    second scatter); here each tie gets all of it. Ties are the post-ReLU zeros, where the ReLU passes no
    gradient anyway, and exact duplicates of a point (speed: docs/experiments.md)."""

    @staticmethod
    def forward(ctx, values, index, size):
        out = values.new_zeros(size, values.shape[1])
        out = out.scatter_reduce(0, index.unsqueeze(1).expand_as(values), values, reduce="amax", include_self=True)
        ctx.save_for_backward(values, index, out)
        return out

    @staticmethod
    def backward(ctx, grad_out):
        values, index, out = ctx.saved_tensors
        winner = values == out.index_select(0, index)  # (P, C)
        return grad_out.index_select(0, index) * winner, None, None


def scatter_max(values: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
    """Per-group max of non-negative ``values (P, C)`` into ``(size, C)`` (empty groups stay 0)."""
    return _ScatterMax.apply(values, index, int(size))


def _conv(c_in: int, c_out: int, kernel: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=(kernel - 1) // 2 if stride == 1 else 0, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


@register("lidar_encoder", "voxelnet")
class VoxelNetEncoder(LidarEncoder):
    def __init__(
        self,
        *,
        out_dim: int,
        point_cloud_range: list[float] | tuple[float, ...],
        voxel_size: list[float] | tuple[float, ...],
        max_points_per_voxel: int = 32,
        max_voxels: int = 40000,
        vfe_widths: list[int] | tuple[int, ...] = (32, 64),
        bev_widths: list[int] | tuple[int, ...] = (64, 64, 128),
        bev_dtype: str = "auto",
    ) -> None:
        super().__init__()
        check_grid("voxelnet", point_cloud_range, voxel_size)
        if len(bev_widths) < 1:
            raise ValueError("voxelnet: bev_widths needs at least one entry (the full-resolution stage)")
        resolve_compute_dtype(bev_dtype, torch.device("cpu"), option="lidar_encoder.bev_dtype")  # fails here if unknown
        self.bev_dtype = bev_dtype
        self.out_dim = int(out_dim)
        self.point_cloud_range = tuple(float(v) for v in point_cloud_range)  # type: ignore[assignment]
        self.voxel_size = tuple(float(v) for v in voxel_size)
        self.max_points_per_voxel = int(max_points_per_voxel)
        self.max_voxels = int(max_voxels)
        self.grid = grid_size(self.point_cloud_range, self.voxel_size)  # (nx, ny, nz)
        self.bev_stride = 2 ** (len(bev_widths) - 1)
        self.bev_cell = self.voxel_size[0] * self.bev_stride
        if abs(self.voxel_size[0] - self.voxel_size[1]) > 1e-9:
            raise ValueError(f"voxelnet: square BEV cells need voxel_size x == y, got {voxel_size}")
        nx, ny, _ = self.grid
        self.bev_shape = (math.ceil(ny / self.bev_stride), math.ceil(nx / self.bev_stride))

        # point features: x, y, z, intensity, offsets to the voxel mean (3) and to the voxel centre (3)
        vfe, c_in = [], 10
        for width in vfe_widths:
            vfe.append(VFELayer(in_dim=c_in, out_dim=int(width)))
            c_in = int(width)
        self.vfe = nn.ModuleList(vfe)
        self.vfe_out = nn.Linear(c_in, c_in)
        self.height_embed = nn.Embedding(self.grid[2], c_in)
        self.middle = nn.Sequential(nn.Linear(c_in, int(bev_widths[0])), nn.ReLU())

        stages = [_conv(int(bev_widths[0]), int(bev_widths[0]), 3, 1)]
        for c_prev, c_next in zip(bev_widths[:-1], bev_widths[1:]):
            stages += [_conv(int(c_prev), int(c_next), 2, 2), _conv(int(c_next), int(c_next), 3, 1)]
        self.bev = nn.Sequential(*stages)
        self.proj = nn.Conv2d(int(bev_widths[-1]), self.out_dim, 1)

    def voxelize(self, points: torch.Tensor, points_mask: torch.Tensor) -> Voxels:
        return voxelize(
            points,
            points_mask,
            point_cloud_range=self.point_cloud_range,
            voxel_size=self.voxel_size,
            max_points_per_voxel=self.max_points_per_voxel,
            max_voxels=self.max_voxels,
        )

    def point_inputs(self, voxels: Voxels) -> torch.Tensor:
        """(P, 10) VFE input: x, y, z, intensity, offset to the voxel's point mean, offset to its centre."""
        points = voxels.point_features
        xyz = points[:, :3]
        intensity = points[:, 3:4] if points.shape[1] > 3 else torch.zeros_like(xyz[:, :1])
        sums = xyz.new_zeros(voxels.num_voxels, 3).index_add_(0, voxels.point_voxel, xyz)
        mean = sums / voxels.num_points.clamp(min=1).unsqueeze(1).to(xyz.dtype)
        zyx = voxels.coords[voxels.point_voxel, 1:].to(xyz.dtype)
        size = xyz.new_tensor(self.voxel_size)
        low = xyz.new_tensor(self.point_cloud_range[:3])
        centre = low + (zyx.flip(1) + 0.5) * size
        return torch.cat((xyz, intensity, xyz - mean[voxels.point_voxel], xyz - centre), dim=1)

    def forward(self, points: torch.Tensor, points_mask: torch.Tensor) -> torch.Tensor:
        batch = points.shape[0]
        nx, ny, _ = self.grid
        voxels = self.voxelize(points, points_mask)
        features = self.point_inputs(voxels)  # (P, 10)
        for layer in self.vfe:
            features = layer(features, voxels.point_voxel, voxels.num_voxels)  # (P, C)
        voxel_features = scatter_max(
            torch.relu(self.vfe_out(features)), voxels.point_voxel, voxels.num_voxels
        )  # (V, C)

        # middle block: height-aware features, max over the voxels of each pillar -> dense BEV
        height = self.height_embed(voxels.coords[:, 1])
        pillar_features = self.middle(voxel_features + height)  # (V, C0), >= 0
        b, y, x = voxels.coords[:, 0], voxels.coords[:, 2], voxels.coords[:, 3]
        pillar = (b * ny + y) * nx + x
        bev = scatter_max(pillar_features, pillar, batch * ny * nx)  # (B*ny*nx, C0)
        bev = bev.view(batch, ny, nx, -1).permute(0, 3, 1, 2)  # (B, C0, ny, nx)
        pad_y, pad_x = (-ny) % self.bev_stride, (-nx) % self.bev_stride
        if pad_y or pad_x:
            bev = nn.functional.pad(bev, (0, pad_x, 0, pad_y))
        bev = self.bev_cnn(bev)  # (B, D, H_l, W_l)
        return bev.permute(0, 2, 3, 1).contiguous()  # (B, H_l, W_l, D)

    def bev_cnn(self, bev: torch.Tensor) -> torch.Tensor:
        """The strided 2D CNN and projection, ``(B, C0, ny, nx) -> (B, D, H_l, W_l)`` in the input's dtype, under
        bf16 autocast when ``bev_dtype`` resolves to bf16 (speed: docs/experiments.md). In float32
        it is float32 also inside a mixed-precision trainer's autocast (whose bf16 / fp16 input it casts up), so
        ``auto`` on hardware without fast bf16 trains in ``bf16-mixed`` too."""
        bf16 = resolve_compute_dtype(self.bev_dtype, bev.device, option="lidar_encoder.bev_dtype") is torch.bfloat16
        if bf16:
            with torch.autocast(device_type=bev.device.type, dtype=torch.bfloat16):
                out = self.proj(self.bev(bev))
        else:
            with torch.autocast(device_type=bev.device.type, enabled=False):
                out = self.proj(self.bev(bev.float()))
        return out.to(bev.dtype)
