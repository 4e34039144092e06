"""``bridge_view``: one sample's reference points, eq.-2 windows and routing, checked against the geometry by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from _scenes import random_scene
from wild_drive.batch import TASKS
from wild_drive.inference.walkthrough import bridge_view
from wild_drive.models.bridges.moroformer import MoRoFormer

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py

RANGE = (-24.0, -8.0, -3.0, 24.0, 40.0, 1.0)
ROUTED = ("terrain", "obstacle", "suggestion")


@pytest.fixture(scope="module")
def bridge() -> MoRoFormer:
    torch.manual_seed(0)
    return MoRoFormer(
        in_dim=16,
        d_llm=24,
        dim=32,
        heads=2,
        queries_per_task=4,
        expert_layers=1,
        compressed_tokens=2,
        window_lidar=3,
        window_camera=5,
        routed_tasks=ROUTED,
        routing="hard",
    ).eval()


def scene(camera_present: bool):
    return random_scene(
        batch=1,
        dim=16,
        lidar_grid=(6, 6),
        camera_grid=(9, 16),
        point_cloud_range=RANGE,
        camera_present=torch.tensor([camera_present]),
        generator=torch.Generator().manual_seed(1),
    )


def test_windows_are_the_cells_around_each_reference_points_projections(bridge):
    s = scene(True)
    view = bridge_view(bridge, s)
    assert view.located_task == [t for t in ROUTED for _ in range(4)]
    assert view.lidar_windows.shape == (12, 6, 6) and view.camera_windows.shape == (12, 9, 16)
    assert view.bev_extent == (-24.0, 24.0, -8.0, 40.0)
    cell = 8.0  # 48 m over 6 cells
    rows, cols = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    K, RT = s.cam_K[0].numpy().astype(float), s.cam_RT[0].numpy().astype(float)
    for q, (x, y, z) in enumerate(view.reference_points.astype(float)):
        centre_row, centre_col = (y + 8.0) / cell - 0.5, (x + 24.0) / cell - 0.5  # cell centres at integers
        expected = np.maximum(abs(rows - centre_row), abs(cols - centre_col)) <= 1.5  # a 3-cell window
        assert (view.lidar_windows[q] == expected).all(), q
        camera = RT[:3, :3] @ [x, y, z] + RT[:3, 3]
        u, v = (K @ camera)[:2] / camera[2]
        assert view.camera_visible[q] == (camera[2] > 0.1)
        if view.camera_visible[q]:
            assert view.camera_pixels[q] == pytest.approx([u, v], abs=1e-3)


def test_routing_shares_sum_to_one_and_a_failed_camera_gets_none(bridge):
    clean, failed = bridge_view(bridge, scene(True)), bridge_view(bridge, scene(False))
    for view in (clean, failed):
        assert list(view.route_shares) == list(TASKS)
        assert all(sum(share) == pytest.approx(1.0) for share in view.route_shares.values())
        assert view.route_shares["weather"] == view.route_shares["drivable"] == [0.0, 0.0, 1.0]  # fixed: fusion
        assert view.route_probs.shape == (12, 3) and view.route_probs.sum(-1) == pytest.approx(np.ones(12))
    assert failed.available.tolist() == [True, False, True]
    assert not failed.camera_windows.any() and failed.lidar_windows.any()
    assert all(share[1] == 0 for share in failed.route_shares.values()) and (failed.route_probs[:, 1] == 0).all()
