"""MoRo-Former's local mask (eq. 2), reference points and their projection through real ORFD calibration."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from _scenes import random_scene
from wild_drive.models.bridges.layers import Attention
from wild_drive.models.bridges.masks import local_mask, reference_grid, window_mask
from wild_drive.models.bridges.moroformer import MoRoFormer
from wild_drive.models.scene import grid_coordinates, project_to_camera_grid


def brute_force_mask(bev_centres, lidar_grid, window_lidar, camera_centres, visible, camera_grid, window_camera):
    batch, queries, _ = bev_centres.shape
    rows = []
    for b in range(batch):
        per_query = []
        for q in range(queries):
            entry = []
            for i in range(lidar_grid[0]):
                for j in range(lidar_grid[1]):
                    entry.append(
                        max(abs(i - bev_centres[b, q, 0].item()), abs(j - bev_centres[b, q, 1].item()))
                        <= window_lidar / 2
                    )
            for i in range(camera_grid[0]):
                for j in range(camera_grid[1]):
                    inside = (
                        max(abs(i - camera_centres[b, q, 0].item()), abs(j - camera_centres[b, q, 1].item()))
                        <= window_camera / 2
                    )
                    entry.append(bool(visible[b, q]) and inside)
            per_query.append(entry)
        rows.append(per_query)
    return torch.tensor(rows)


@pytest.mark.parametrize("window_lidar, window_camera", [(3, 5), (4, 2), (1, 1)])
def test_local_mask_matches_brute_force(window_lidar, window_camera):
    generator = torch.Generator().manual_seed(0)
    lidar_grid, camera_grid = (6, 7), (4, 9)
    bev = torch.rand(2, 5, 2, generator=generator) * 8 - 1  # some centres off the grid
    cam = torch.rand(2, 5, 2, generator=generator) * 10 - 1
    visible = torch.rand(2, 5, generator=generator) > 0.3
    mask = local_mask(
        bev_centres=bev,
        lidar_coords=grid_coordinates(*lidar_grid),
        window_lidar=window_lidar,
        camera_centres=cam,
        camera_visible=visible,
        camera_coords=grid_coordinates(*camera_grid),
        window_camera=window_camera,
    )
    expected = brute_force_mask(bev, lidar_grid, window_lidar, cam, visible, camera_grid, window_camera)
    assert torch.equal(mask, expected)
    assert mask.any() and not mask.all()


def test_window_of_nan_centre_is_empty():
    assert not window_mask(torch.full((1, 1, 2), float("nan")), grid_coordinates(3, 3), 5).any()


def test_a_router_query_attends_only_inside_its_windows():
    """Perturbing tokens outside a query's window leaves its masked cross-attention output unchanged."""
    torch.manual_seed(0)
    bridge = MoRoFormer(
        in_dim=16,
        d_llm=8,
        dim=16,
        heads=2,
        queries_per_task=4,
        expert_layers=1,
        compressed_tokens=1,
        window_lidar=3,
        window_camera=3,
    )
    scene = random_scene(1, 16)
    mask = bridge.router_mask(scene)  # (1, Q_r, N)
    query = 0
    inside = mask[0, query]
    assert inside[: scene.num_lidar].any() and inside[scene.num_lidar :].any()
    assert not inside.all()
    attention = Attention(dim=16, heads=2)
    context = torch.randn(1, inside.numel(), 16)
    queries = torch.randn(1, mask.shape[1], 16)
    before = attention(queries, context, mask)[0, query]
    outside_changed = context.clone()
    outside_changed[0, ~inside] += 5 * torch.randn(int((~inside).sum()), 16)
    torch.testing.assert_close(attention(queries, outside_changed, mask)[0, query], before)
    inside_changed = context.clone()
    inside_changed[0, inside] += 5 * torch.randn(int(inside.sum()), 16)
    assert not torch.allclose(attention(queries, inside_changed, mask)[0, query], before)


def test_all_masked_rows_give_zero_not_nan():
    attention = Attention(dim=8, heads=2)
    mask = torch.zeros(2, 3, 5, dtype=torch.bool)
    mask[0, 0, 1] = True
    out = attention(torch.randn(2, 3, 8), torch.randn(2, 5, 8), mask)
    assert torch.isfinite(out).all()
    bias = attention.out.bias
    torch.testing.assert_close(out[1], bias.expand(3, 8))  # no key -> zero attention, only the output bias
    assert not torch.allclose(out[0, 0], bias)


def test_reference_grid_is_in_front_of_the_vehicle():
    points = reference_grid(64, x_range=(-10, 10), y_range=(6, 36), z=-1.7)
    assert points.shape == (64, 3)
    assert points[:, 1].min() == 6 and points[:, 1].max() == 36 and (points[:, 2] == -1.7).all()
    assert (points[:, 0].abs() <= points[:, 1] * torch.tan(torch.deg2rad(torch.tensor(20.0))) + 1e-5).all()
    assert (points[:, 0].abs() <= 10).all()
    assert len({tuple(p) for p in points.tolist()}) == 64
    assert reference_grid(8).shape == (8, 3)


def read_calib(path: Path) -> dict[str, torch.Tensor]:
    """Minimal parser of ORAD-3D's calib/<ts>.txt (key: floats per line)."""
    values = {}
    for line in path.read_text().splitlines():
        key, _, numbers = line.partition(":")
        values[key.strip()] = torch.tensor([float(v) for v in numbers.split()], dtype=torch.float64)
    return {"cam_K": values["cam_K"].view(3, 3), "cam_RT": values["cam_RT"].view(4, 4)}


@pytest.mark.parametrize("width, height", [(1280, 720), (256, 144)])
def test_orfd_calibration_projects_reference_points_into_the_camera_grid(width, height, orfd_sample):
    calib = read_calib(sorted((orfd_sample / "calib").glob("*.txt"))[0])
    k = calib["cam_K"].clone()
    k[0] *= width / 1280
    k[1] *= height / 720
    points = reference_grid(64, x_range=(-10, 10), y_range=(6, 36), z=-1.7).double()[None]
    grid, in_front = project_to_camera_grid(points, k[None], calib["cam_RT"][None], stride=16)
    rows, cols = height / 16, width / 16
    assert in_front.all()
    assert (grid[..., 0] >= -0.5).all() and (grid[..., 0] <= rows - 0.5).all()
    assert (grid[..., 1] >= -0.5).all() and (grid[..., 1] <= cols - 0.5).all()
    # ground points farther ahead project higher in the image (closer to the horizon)
    near, far = grid[0, 0, 0], grid[0, -1, 0]
    assert far < near
    # a point behind the vehicle is not in front of the camera
    _, behind = project_to_camera_grid(
        torch.tensor([[[0.0, -10.0, -1.7]]], dtype=torch.float64), k[None], calib["cam_RT"][None], 16
    )
    assert not behind.any()
