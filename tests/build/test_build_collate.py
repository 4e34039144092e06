"""collate: stacking, point padding with a mask, seeded subsampling, availability target."""

from __future__ import annotations

import torch

from wild_drive.batch import HORIZONS_S, Batch
from wild_drive.data.collate import Collate, collate


def sample(n_points: int, ts: int, camera: bool = True, lidar: bool = True) -> dict:
    pts = torch.arange(n_points * 5, dtype=torch.float32).reshape(n_points, 5)
    t = len(HORIZONS_S)
    return {
        "image": torch.rand(3, 8, 12),
        "points": pts,
        "cam_K": torch.eye(3),
        "cam_RT": torch.eye(4),
        "waypoints": torch.ones(t, 2),
        "waypoint_mask": torch.tensor([True] * (t - 1) + [False]),
        "velocity": torch.tensor([0.0, 2.0]),
        "action": 1,
        "caption": "c",
        "labels": {"weather": "sunny"},
        "weather": "sunny",
        "illumination": "daylight",
        "sequence": "s",
        "timestamp": ts,
        "camera_present": camera,
        "lidar_present": lidar,
    }


def test_pads_points_and_drops_the_ring():
    batch = collate([sample(5, 1), sample(0, 2, lidar=False), sample(3, 3, camera=False)])
    assert isinstance(batch, Batch)
    assert batch.points.shape == (3, 5, 4) and batch.points_mask.sum(1).tolist() == [5, 0, 3]
    assert torch.equal(batch.points[0], sample(5, 1)["points"][:, :4])
    assert batch.points[2, 3:].abs().sum() == 0
    assert batch.extras["availability"].tolist() == [2, 1, 0]
    assert batch.camera_present.tolist() == [True, True, False] and batch.lidar_present.tolist() == [True, False, True]
    assert batch.waypoints.shape == (3, len(HORIZONS_S), 2) and batch.action.dtype == torch.long


def test_all_empty_clouds_keep_one_masked_slot():
    batch = collate([sample(0, 1, lidar=False), sample(0, 2, lidar=False)])
    assert batch.points.shape == (2, 1, 4) and not batch.points_mask.any()


def test_max_points_subsamples_reproducibly():
    samples = [sample(100, 1), sample(20, 2)]
    a, b = Collate(max_points=30, seed=1)(samples), Collate(max_points=30, seed=1)(samples)
    c = Collate(max_points=30, seed=2)(samples)
    assert a.points.shape == (2, 30, 4) and a.points_mask.sum(1).tolist() == [30, 20]
    assert torch.equal(a.points, b.points) and not torch.equal(a.points, c.points)
    rows = {tuple(r.tolist()) for r in samples[0]["points"][:, :4]}
    assert all(tuple(r.tolist()) in rows for r in a.points[0])  # a subset of the real points
