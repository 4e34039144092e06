"""The fused scene token sequence ``F'_lc = [F'_l ; F'_c]`` (paper III-A) that every bridge consumes.

:func:`scene_features` is the pure constructor from the two encoder outputs plus the batch's
calibration and availability; :func:`encode_scene` runs the encoders on a :class:`~wild_drive.batch.Batch`.
A modality can be absent per sample (``*_present`` False: its tokens are marked invalid, never
zero-filled into attention) or for the whole model (encoder ``None``: zero tokens of that modality).
Grid coordinates follow ``wild_drive.models.encoders.base`` (cell centres at integer (row, col)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from wild_drive.models.encoders.base import metric_to_bev

if TYPE_CHECKING:
    from wild_drive.batch import Batch
    from wild_drive.models.encoders.base import CameraEncoder, LidarEncoder

LIDAR, CAMERA = 0, 1  # values of ``SceneFeatures.token_modality``


@dataclass
class SceneFeatures:
    lidar_tokens: torch.Tensor  # (B, N_l, D) flattened BEV, row-major over (H_l, W_l); N_l = 0 without LiDAR encoder
    camera_tokens: torch.Tensor  # (B, N_c, D) flattened camera grid, row-major over (H_c, W_c)
    lidar_valid: torch.Tensor  # (B, N_l) bool, False where the sample's LiDAR is absent
    camera_valid: torch.Tensor  # (B, N_c) bool
    lidar_grid: tuple[int, int]  # (H_l, W_l); (0, 0) without LiDAR encoder
    camera_grid: tuple[int, int]  # (H_c, W_c)
    lidar_coords: torch.Tensor  # (N_l, 2) float [row, col] of each LiDAR token (phi_l of eq. 2)
    camera_coords: torch.Tensor  # (N_c, 2) float [row, col] of each camera token (phi_c of eq. 2)
    cam_K: torch.Tensor  # (B, 3, 3) at the image's resolution
    cam_RT: torch.Tensor  # (B, 4, 4) vehicle -> camera
    camera_stride: float  # pixels per camera cell
    point_cloud_range: tuple[float, ...] | None  # LiDAR encoder's range (None without LiDAR encoder)
    bev_cell: float | None  # metres per BEV cell
    lidar_present: torch.Tensor  # (B,) bool (False for every sample without LiDAR encoder)
    camera_present: torch.Tensor  # (B,) bool

    @property
    def batch_size(self) -> int:
        return int(self.lidar_tokens.shape[0])

    @property
    def dim(self) -> int:
        return int(self.lidar_tokens.shape[-1])

    @property
    def num_lidar(self) -> int:
        return int(self.lidar_tokens.shape[1])

    @property
    def num_camera(self) -> int:
        return int(self.camera_tokens.shape[1])

    @property
    def fused_tokens(self) -> torch.Tensor:
        return torch.cat((self.lidar_tokens, self.camera_tokens), dim=1)  # (B, N_l + N_c, D)

    @property
    def fused_valid(self) -> torch.Tensor:
        return torch.cat((self.lidar_valid, self.camera_valid), dim=1)  # (B, N_l + N_c)

    @property
    def token_modality(self) -> torch.Tensor:
        """(N_l + N_c,) long: ``LIDAR`` (0) or ``CAMERA`` (1) per fused token."""
        device = self.lidar_tokens.device
        return torch.cat(
            (
                torch.full((self.num_lidar,), LIDAR, dtype=torch.long, device=device),
                torch.full((self.num_camera,), CAMERA, dtype=torch.long, device=device),
            )
        )

    def token_positions(self) -> torch.Tensor:
        """``(N_l + N_c, 3)`` per fused token: its cell's [row, col] in [0, 1] of its own grid, and its modality."""
        from wild_drive.models.bridges.layers import unit_coordinates

        lidar = unit_coordinates(self.lidar_coords.float(), self.lidar_grid)  # (N_l, 2)
        camera = unit_coordinates(self.camera_coords.float(), self.camera_grid)  # (N_c, 2)
        return torch.cat((torch.cat((lidar, camera)), self.token_modality[:, None].float()), dim=1)

    def project_to_bev(self, xyz: torch.Tensor) -> torch.Tensor:
        """Vehicle-frame points ``(B, Q, 3)`` -> BEV grid ``(B, Q, 2)`` [row, col] (pi_l of eq. 2)."""
        if self.point_cloud_range is None or self.bev_cell is None:
            return xyz.new_full((*xyz.shape[:-1], 2), float("nan"))
        return metric_to_bev(xyz[..., :2], self.point_cloud_range, self.bev_cell)

    def project_to_camera(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Vehicle-frame points ``(B, Q, 3)`` -> camera grid ``(B, Q, 2)`` [row, col] and ``(B, Q)`` in-front flag."""
        return project_to_camera_grid(xyz, self.cam_K, self.cam_RT, self.camera_stride)


def grid_coordinates(height: int, width: int, *, device=None) -> torch.Tensor:
    """(height * width, 2) float [row, col] of the cells of a row-major flattened grid."""
    rows = torch.arange(height, device=device, dtype=torch.float32)
    cols = torch.arange(width, device=device, dtype=torch.float32)
    return torch.stack(torch.meshgrid(rows, cols, indexing="ij"), dim=-1).reshape(-1, 2)


def project_to_pixels(xyz: torch.Tensor, cam_K: torch.Tensor, cam_RT: torch.Tensor, *, min_depth: float = 0.1):
    """Vehicle-frame ``(B, Q, 3)`` -> pixels ``(B, Q, 2)`` [u, v] and ``(B, Q)`` bool depth > ``min_depth``."""
    rotation, translation = cam_RT[:, :3, :3], cam_RT[:, :3, 3]
    cam = torch.einsum("bij,bqj->bqi", rotation, xyz) + translation[:, None]  # (B, Q, 3)
    depth = cam[..., 2]
    in_front = depth > min_depth
    uvw = torch.einsum("bij,bqj->bqi", cam_K, cam)
    uv = uvw[..., :2] / depth.clamp(min=min_depth).unsqueeze(-1)
    return uv, in_front


def project_to_camera_grid(xyz, cam_K, cam_RT, stride: float):
    """Vehicle-frame ``(B, Q, 3)`` -> camera grid ``(B, Q, 2)`` [row, col] and in-front flag ``(B, Q)``."""
    uv, in_front = project_to_pixels(xyz, cam_K, cam_RT)
    grid = torch.stack((uv[..., 1], uv[..., 0]), dim=-1) / float(stride) - 0.5
    return grid, in_front


def scene_features(
    *,
    lidar_bev: torch.Tensor | None,
    camera_features: torch.Tensor | None,
    cam_K: torch.Tensor,
    cam_RT: torch.Tensor,
    lidar_present: torch.Tensor,
    camera_present: torch.Tensor,
    camera_stride: float = 16.0,
    point_cloud_range=None,
    bev_cell: float | None = None,
) -> SceneFeatures:
    """Build :class:`SceneFeatures` from ``F_l (B, H_l, W_l, D)`` and ``F_c (B, H_c, W_c, D)`` (either may be None)."""
    if lidar_bev is None and camera_features is None:
        raise ValueError("scene_features: at least one of lidar_bev / camera_features is needed")
    for name, grid in (("lidar_bev", lidar_bev), ("camera_features", camera_features)):
        if grid is not None and grid.dim() != 4:
            raise ValueError(f"scene_features: {name} must be (B, H, W, D), got {tuple(grid.shape)}")
    reference = lidar_bev if lidar_bev is not None else camera_features
    batch, dim, device = reference.shape[0], reference.shape[-1], reference.device
    if lidar_bev is not None and camera_features is not None and lidar_bev.shape[-1] != camera_features.shape[-1]:
        raise ValueError(
            f"scene_features: LiDAR width {lidar_bev.shape[-1]} != camera width {camera_features.shape[-1]} "
            "(both encoders' out_dim must be model_dim)"
        )
    if lidar_bev is not None and (point_cloud_range is None or bev_cell is None):
        raise ValueError("scene_features: lidar_bev needs point_cloud_range and bev_cell")

    def flatten(grid: torch.Tensor | None, present: torch.Tensor):
        if grid is None:
            empty = reference.new_zeros(batch, 0, dim)
            return empty, present.new_zeros(batch, 0), (0, 0), grid_coordinates(0, 0, device=device)
        _, height, width, _ = grid.shape
        tokens = grid.reshape(batch, height * width, dim)
        valid = present.bool().to(device)[:, None].expand(batch, height * width)
        return tokens, valid, (height, width), grid_coordinates(height, width, device=device)

    lidar_present = lidar_present.bool().to(device) & (lidar_bev is not None)
    camera_present = camera_present.bool().to(device) & (camera_features is not None)
    lidar_tokens, lidar_valid, lidar_grid, lidar_coords = flatten(lidar_bev, lidar_present)
    camera_tokens, camera_valid, camera_grid, camera_coords = flatten(camera_features, camera_present)
    return SceneFeatures(
        lidar_tokens=lidar_tokens,
        camera_tokens=camera_tokens,
        lidar_valid=lidar_valid,
        camera_valid=camera_valid,
        lidar_grid=lidar_grid,
        camera_grid=camera_grid,
        lidar_coords=lidar_coords,
        camera_coords=camera_coords,
        cam_K=cam_K.to(device),
        cam_RT=cam_RT.to(device),
        camera_stride=float(camera_stride),
        point_cloud_range=tuple(point_cloud_range) if lidar_bev is not None else None,
        bev_cell=float(bev_cell) if lidar_bev is not None else None,
        lidar_present=lidar_present,
        camera_present=camera_present,
    )


def encode_scene(
    camera_encoder: "CameraEncoder | None",
    lidar_encoder: "LidarEncoder | None",
    batch: "Batch",
    *,
    camera_features: torch.Tensor | None = None,
    lidar_bev: torch.Tensor | None = None,
) -> SceneFeatures:
    """Run both encoders (either may be None: camera-only / LiDAR-only models) and fuse their tokens;
    ``camera_features`` / ``lidar_bev`` given: that encoder's output as computed before (a frozen encoder's cache),
    and that encoder does not run."""
    if camera_encoder is None:
        camera = None
    else:
        camera = camera_encoder(batch.image) if camera_features is None else camera_features  # (B, H_c, W_c, D)
    if lidar_encoder is None:
        lidar = None
    else:
        lidar = lidar_encoder(batch.points, batch.points_mask) if lidar_bev is None else lidar_bev  # (B, H_l, W_l, D)
    return scene_features(
        lidar_bev=lidar,
        camera_features=camera,
        cam_K=batch.cam_K,
        cam_RT=batch.cam_RT,
        lidar_present=batch.lidar_present,
        camera_present=batch.camera_present,
        camera_stride=camera_encoder.stride if camera_encoder is not None else 16.0,
        point_cloud_range=getattr(lidar_encoder, "point_cloud_range", None),
        bev_cell=getattr(lidar_encoder, "bev_cell", None),
    )
