"""MoRo-Former reads what lies at its located queries' reference points (the locality of eq. 2).

The scene: noise tokens on a 24 x 24 BEV grid (2 m cells) and a 9 x 16 camera grid, the real ORFD calibration; for
each of the K located queries one of 4 classes is written, as a one-hot code, into the BEV cell nearest to its
reference point and into the camera cell nearest to where that point projects. The answer of slot j is the class at query j's point. A
linear reader on the bridge's tokens must tell all K answers apart, which a bridge whose queries decode one pooled
view cannot do: the classes' codes add up and which class lay where is lost.
"""

from __future__ import annotations

import pytest
import torch
from torch.nn import functional as F

from _scenes import calibration
from wild_drive.models.bridges.masks import window_mask
from wild_drive.models.bridges.moroformer import MoRoFormer
from wild_drive.models.scene import scene_features

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("one_thread")]

LIDAR_GRID, CAMERA_GRID, RANGE = (24, 24), (9, 16), (-24.0, -8.0, -3.0, 24.0, 40.0, 1.0)
K, CLASSES, WIDTH = 4, 4, 16
BOTH, LIDAR_ONLY, CAMERA_ONLY = (True, True), (True, False), (False, True)


class CollapsedQueries(MoRoFormer):
    """Every query of the task the same vector at the same reference point (the grid's centre)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.reference_points = self.reference_points.mean(0, keepdim=True).expand_as(self.reference_points).clone()

    def grouped_queries(self) -> torch.Tensor:
        queries = super().grouped_queries()
        return queries.mean(0, keepdim=True).expand_as(queries)


def local_cell_batch(bridge: MoRoFormer, size: int, generator: torch.Generator, present=None):
    """``(scene, labels (size, K))``; ``present`` (lidar, camera) for every sample, or None: per sample LiDAR-only,
    camera-only or both with equal chance (the paper's modality drop)."""
    if present is None:
        pick = torch.randint(3, (size,), generator=generator)
        lidar_present, camera_present = pick != 1, pick != 0
    else:
        lidar_present, camera_present = torch.full((size,), present[0]), torch.full((size,), present[1])
    cam_K, cam_RT = calibration(size, CAMERA_GRID[1] * 16, CAMERA_GRID[0] * 16)
    lidar = torch.randn(size, *LIDAR_GRID, WIDTH, generator=generator)
    camera = torch.randn(size, *CAMERA_GRID, WIDTH, generator=generator)
    scene = scene_features(
        lidar_bev=lidar,
        camera_features=camera,
        cam_K=cam_K,
        cam_RT=cam_RT,
        lidar_present=lidar_present,
        camera_present=camera_present,
        camera_stride=16,
        point_cloud_range=RANGE,
        bev_cell=2.0,
    )
    # where each query's reference point lies, from the geometry itself: metric point -> BEV cell, pinhole -> camera cell
    points = MoRoFormer(
        in_dim=WIDTH,
        d_llm=8,
        dim=16,
        heads=2,
        tasks=("obstacle",),
        queries_per_task=K,
        routed_tasks=("obstacle",),
        reference_y=(10.0, 30.0),
    ).reference_points  # (K, 3)
    points = points[None].expand(size, -1, -1)
    bev, (camera_cells, _) = scene.project_to_bev(points), scene.project_to_camera(points)
    labels = torch.randint(CLASSES, (size, K), generator=generator)
    codes = 4.0 * F.one_hot(labels, WIDTH).float()  # (size, K, WIDTH)
    lidar_tokens, camera_tokens = scene.lidar_tokens.clone(), scene.camera_tokens.clone()
    for j in range(K):  # the cells nearest to point j's projections (cell centres at integer coordinates)
        lidar_cell = window_mask(bev[:, j : j + 1].round(), scene.lidar_coords, 1.0)[:, 0]  # (size, N_l)
        camera_cell = window_mask(camera_cells[:, j : j + 1].round(), scene.camera_coords, 1.0)[:, 0]  # (size, N_c)
        assert lidar_cell.sum(-1).eq(1).all() and camera_cell.sum(-1).eq(1).all()
        lidar_tokens = lidar_tokens + lidar_cell[..., None] * codes[:, j, None]
        camera_tokens = camera_tokens + camera_cell[..., None] * codes[:, j, None]
    scene.lidar_tokens, scene.camera_tokens = lidar_tokens, camera_tokens
    return scene, labels


def train_and_read(bridge_class=MoRoFormer, steps: int = 300, **options) -> dict[tuple[bool, bool], float]:
    """Train the bridge and a linear reader on its tokens; accuracy over the K answers per modality setting.
    The departures the locality rests on are on unless ``options`` say otherwise: windowed experts and query identity."""
    torch.manual_seed(0)
    options = {"expert_windows": True, "query_identity": True, **options}
    bridge = bridge_class(
        in_dim=WIDTH,
        d_llm=32,
        dim=32,
        heads=2,
        tasks=("obstacle",),
        queries_per_task=K,
        routed_tasks=("obstacle",),
        expert_layers=1,
        compressed_tokens=K,
        compression="none",
        window_lidar=5,
        window_camera=5,
        reference_y=(10.0, 30.0),
        routing="all",
        **options,
    )
    reader = torch.nn.Linear(bridge.num_tokens * 32, K * CLASSES)
    optimiser = torch.optim.AdamW([*bridge.parameters(), *reader.parameters()], lr=2e-3)
    generator = torch.Generator().manual_seed(1)

    def logits(scene):
        return reader(bridge(scene).tokens.flatten(1)).view(-1, K, CLASSES)

    for _ in range(steps):
        scene, labels = local_cell_batch(bridge, 32, generator)
        loss = F.cross_entropy(logits(scene).flatten(0, 1), labels.flatten())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    bridge.eval()
    held_out = torch.Generator().manual_seed(2)
    accuracy = {}
    with torch.no_grad():
        for present in (BOTH, LIDAR_ONLY, CAMERA_ONLY):
            scene, labels = local_cell_batch(bridge, 256, held_out, present)
            accuracy[present] = (logits(scene).argmax(-1) == labels).float().mean().item()
    return accuracy


def test_located_queries_read_the_cell_at_their_reference_point_with_either_modality():
    accuracy = train_and_read()
    assert min(accuracy.values()) >= 0.95, accuracy  # measured 0.998 / 0.977 / 0.975 (both / LiDAR / camera)


def test_queries_collapsed_into_one_place_and_vector_do_not():
    accuracy = train_and_read(CollapsedQueries)
    assert max(accuracy.values()) < 0.5, accuracy  # chance is 0.25; measured 0.24 / 0.26 / 0.25


def test_without_the_windows_the_queries_do_not_tell_the_cells_apart():
    accuracy = train_and_read(expert_windows=False)
    assert max(accuracy.values()) < 0.8, accuracy  # measured 0.23 / 0.26 / 0.25
