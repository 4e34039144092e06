"""``voxelnet_3d``: VoxelNet as its own paper builds it (Zhou & Tuzel, CVPR 2018), the paper-size LiDAR encoder.

points -> voxels of at most T points -> VFE-1, VFE-2 (point-wise FC-BN-ReLU, element-wise max per voxel, the
concatenation of point-wise and voxel-wise features) -> FC-BN-ReLU and max per voxel -> the 4D sparse tensor ->
convolutional middle layers (Conv3D-BN-ReLU shrinking the height, ``conv3d_middle.py``: spconv or dense) ->
``(B, C * D', ny, nx)`` -> the region proposal network's blocks (each a stride-2 3x3 Conv2D, then 3x3 Conv2Ds) ->
every block's output brought to the last block's resolution and concatenated -> 1x1 projection
-> ``F_l (B, H_l, W_l, D)``. VoxelNet brings the blocks up to the first block's resolution with deconvolutions for
its detection heads; here the bridge reads tokens, so they meet on the coarse grid (strided convolutions).

Grid: ``bev_cell = voxel_size * 2 ** len(rpn_blocks)``. The 3x3 stride-2 convolutions (padding 1) centre output cell
i on voxel column ``s * i`` where ``encoders.base`` puts its centre at ``s * i + (s - 1) / 2``: the receptive field's
centre sits 3.5 voxels (0.7 m at 0.2 m voxels, stride 8) towards the range's origin from the cell centre, inside
the 1.6 m cell.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

from wild_drive.models.encoders.base import LidarEncoder
from wild_drive.models.encoders.conv3d_middle import Conv3dMiddle
from wild_drive.models.encoders.voxelize import Voxels, check_grid, grid_size, voxelize
from wild_drive.models.encoders.voxelnet import VFELayer, scatter_max
from wild_drive.registry import register

POINT_INPUTS = 7  # x, y, z, reflectance, offsets to the voxel's point centroid (VoxelNet section 2.1.1)


def _conv2d(c_in: int, c_out: int, *, kernel: int, stride: int, padding: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=padding, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


def point_inputs(voxels: Voxels) -> torch.Tensor:
    """``(P, 7)`` VFE input of the kept points: x, y, z, reflectance, and each minus its voxel's point centroid."""
    points = voxels.point_features
    xyz = points[:, :3]
    reflectance = points[:, 3:4] if points.shape[1] > 3 else torch.zeros_like(xyz[:, :1])
    sums = xyz.new_zeros(voxels.num_voxels, 3).index_add_(0, voxels.point_voxel, xyz)
    centroid = sums / voxels.num_points.clamp(min=1).unsqueeze(1).to(xyz.dtype)  # (V, 3)
    return torch.cat((xyz, reflectance, xyz - centroid[voxels.point_voxel]), dim=1)


class FCMaxPool(nn.Module):
    """The FC closing the VFE stack: point-wise Linear-BN-ReLU, then the element-wise max of each voxel."""

    def __init__(self, *, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_dim, out_dim, bias=False)
        self.norm = nn.BatchNorm1d(out_dim)

    def forward(self, features: torch.Tensor, point_voxel: torch.Tensor, num_voxels: int) -> torch.Tensor:
        return scatter_max(torch.relu(self.norm(self.linear(features))), point_voxel, num_voxels)  # (V, C)


@register("lidar_encoder", "voxelnet_3d")
class VoxelNet3DEncoder(LidarEncoder):
    """``points (B, N, 4)`` + ``points_mask (B, N)`` -> ``F_l (B, H_l, W_l, out_dim)``; ``middle_layers`` are
    ``{width, stride, padding}`` (z, y, x) Conv3Ds, ``rpn_blocks`` ``{width, layers}`` (``conf/lidar_encoder/voxelnet.yaml``)."""

    def __init__(
        self,
        *,
        out_dim: int,
        point_cloud_range: Sequence[float],
        voxel_size: Sequence[float],
        max_points_per_voxel: int = 35,
        max_voxels: int = 40000,
        vfe_widths: Sequence[int] = (32, 128),
        fc_width: int = 128,
        middle_layers: Sequence[Mapping[str, Any]],
        rpn_blocks: Sequence[Mapping[str, Any]],
        rpn_concat_width: int = 256,
        sparse: Any = "auto",
    ) -> None:
        super().__init__()
        check_grid("voxelnet_3d", point_cloud_range, voxel_size)
        if abs(float(voxel_size[0]) - float(voxel_size[1])) > 1e-9:
            raise ValueError(f"voxelnet_3d: square BEV cells need voxel_size x == y, got {voxel_size}")
        if not rpn_blocks:
            raise ValueError("voxelnet_3d: rpn_blocks needs at least one block")
        self.out_dim = int(out_dim)
        self.point_cloud_range = tuple(float(v) for v in point_cloud_range)  # type: ignore[assignment]
        self.voxel_size = tuple(float(v) for v in voxel_size)
        self.max_points_per_voxel = int(max_points_per_voxel)
        self.max_voxels = int(max_voxels)
        self.grid = grid_size(self.point_cloud_range, self.voxel_size)  # (nx, ny, nz)
        nx, ny, nz = self.grid

        vfe, c_in = [], POINT_INPUTS
        for width in vfe_widths:
            vfe.append(VFELayer(in_dim=c_in, out_dim=int(width)))
            c_in = int(width)
        self.vfe = nn.ModuleList(vfe)
        self.fc = FCMaxPool(in_dim=c_in, out_dim=int(fc_width))
        self.middle = Conv3dMiddle(in_dim=int(fc_width), layers=list(middle_layers), sparse=sparse)
        c_bev = self.middle.out_dim * self.middle.out_depth(nz)  # the height folded into channels

        blocks, widths = [], []
        for i, block in enumerate(rpn_blocks):
            width, layers = int(block["width"]), int(block["layers"])
            if layers < 1:
                raise ValueError(f"voxelnet_3d: rpn_blocks[{i}] needs layers >= 1, got {block}")
            convs = [_conv2d(c_bev, width, kernel=3, stride=2, padding=1)]
            convs += [_conv2d(width, width, kernel=3, stride=1, padding=1) for _ in range(layers - 1)]
            blocks.append(nn.Sequential(*convs))
            widths.append(width)
            c_bev = width
        self.rpn = nn.ModuleList(blocks)
        last = len(blocks) - 1
        self.to_tokens = nn.ModuleList(  # block i's output is 2 ** (last - i) times finer than the last block's
            _conv2d(w, int(rpn_concat_width), kernel=2 ** (last - i), stride=2 ** (last - i), padding=0)
            for i, w in enumerate(widths)
        )
        self.proj = nn.Conv2d(int(rpn_concat_width) * len(blocks), self.out_dim, 1)
        self.bev_stride = 2 ** len(blocks)
        self.bev_cell = self.voxel_size[0] * self.bev_stride
        self.bev_shape = (math.ceil(ny / self.bev_stride), math.ceil(nx / self.bev_stride))

    def voxelize(self, points: torch.Tensor, points_mask: torch.Tensor) -> Voxels:
        return voxelize(
            points,
            points_mask,
            point_cloud_range=self.point_cloud_range,
            voxel_size=self.voxel_size,
            max_points_per_voxel=self.max_points_per_voxel,
            max_voxels=self.max_voxels,
        )

    def voxel_features(self, voxels: Voxels) -> torch.Tensor:
        """The VFE stack: ``(V, fc_width)`` one feature per non-empty voxel."""
        features = point_inputs(voxels)  # (P, 7)
        for layer in self.vfe:
            features = layer(features, voxels.point_voxel, voxels.num_voxels)  # (P, C)
        return self.fc(features, voxels.point_voxel, voxels.num_voxels)  # (V, C)

    def forward(self, points: torch.Tensor, points_mask: torch.Tensor) -> torch.Tensor:
        batch = points.shape[0]
        voxels = self.voxelize(points, points_mask)
        volume = self.middle(self.voxel_features(voxels), voxels.coords, batch, self.grid)  # (B, C, D', ny, nx)
        bev = volume.flatten(1, 2)  # (B, C * D', ny, nx)
        pad_y, pad_x = (-bev.shape[2]) % self.bev_stride, (-bev.shape[3]) % self.bev_stride
        if pad_y or pad_x:
            bev = nn.functional.pad(bev, (0, pad_x, 0, pad_y))
        scales = []
        for block, to_tokens in zip(self.rpn, self.to_tokens):
            bev = block(bev)  # (B, C_i, ny / 2^(i+1), nx / 2^(i+1))
            scales.append(to_tokens(bev))  # (B, rpn_concat_width, H_l, W_l)
        tokens = self.proj(torch.cat(scales, dim=1))  # (B, D, H_l, W_l)
        return tokens.permute(0, 2, 3, 1).contiguous()  # (B, H_l, W_l, D)
