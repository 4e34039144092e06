"""Synthetic SceneFeatures for the bridge tests (real ORFD calibration, scaled to the image size)."""

from __future__ import annotations

import torch

from wild_drive.models.scene import scene_features

# The ORFD sample's calibration (tests/data/orfd-sample/y0613_1242/calib/1623721491895.txt), also parsed from the file
# in test_masks.py.
ORFD_K = [[1487.752825, 0.0, 625.011716], [0.0, 1471.063437, 376.483801], [0.0, 0.0, 1.0]]
ORFD_RT = [
    [0.9990242442017794, -0.03870134489718302, -0.02127828471028577, 0.0019129833672195673],
    [-0.025608957095939373, -0.1150890189011354, -0.9930250243799661, 0.1408030241727829],
    [0.03598250704885683, 0.9926009891348704, -0.11596782120465826, 0.08308956027030945],
    [0.0, 0.0, 0.0, 1.0],
]


def calibration(batch: int, image_width: int = 256, image_height: int = 144):
    """ORFD's K rescaled from 1280x720 to the given image size, and its vehicle->camera RT."""
    k = torch.tensor(ORFD_K)
    k[0] *= image_width / 1280.0
    k[1] *= image_height / 720.0
    return k.expand(batch, 3, 3).clone(), torch.tensor(ORFD_RT).expand(batch, 4, 4).clone()


def random_scene(
    batch: int = 2,
    dim: int = 32,
    lidar_grid=(6, 6),
    camera_grid=(9, 16),
    *,
    lidar_present=None,
    camera_present=None,
    point_cloud_range=(-24.0, -8.0, -3.0, 24.0, 40.0, 1.0),
    generator=None,
):
    """A scene of random tokens; the BEV cell follows from the range and the grid size."""
    cam_K, cam_RT = calibration(batch, camera_grid[1] * 16, camera_grid[0] * 16)
    lidar = torch.randn(batch, *lidar_grid, dim, generator=generator) if lidar_grid else None
    camera = torch.randn(batch, *camera_grid, dim, generator=generator) if camera_grid else None
    bev_cell = (point_cloud_range[4] - point_cloud_range[1]) / lidar_grid[0] if lidar_grid else None
    return scene_features(
        lidar_bev=lidar,
        camera_features=camera,
        cam_K=cam_K,
        cam_RT=cam_RT,
        lidar_present=torch.ones(batch, dtype=torch.bool) if lidar_present is None else lidar_present,
        camera_present=torch.ones(batch, dtype=torch.bool) if camera_present is None else camera_present,
        camera_stride=16,
        point_cloud_range=point_cloud_range,
        bev_cell=bev_cell,
    )
