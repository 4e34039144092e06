"""LiDAR degradations on ``points`` (N, 5): x, y, z, intensity, ring (vehicle frame)."""

from __future__ import annotations

import torch

from wild_drive.data.corruptions.base import Corruption
from wild_drive.registry import register

RING = 4


class LidarCorruption(Corruption):
    modality = "lidar"

    def apply(self, sample: dict, generator: torch.Generator) -> dict:
        sample["points"] = self.corrupt(sample["points"], generator)
        return sample

    def corrupt(self, points: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        raise NotImplementedError


def _rings(points: torch.Tensor) -> torch.Tensor:
    if points.shape[-1] <= RING:
        raise ValueError(f"beam corruptions need the ring index: points must be (N, 5), got {tuple(points.shape)}")
    return points[:, RING].round().long()


@register("corruption", "lidar_failure")
class LidarFailure(LidarCorruption):
    """LiDAR failure: an empty cloud and ``lidar_present`` False (severity has no effect)."""

    def apply(self, sample: dict, generator: torch.Generator) -> dict:
        sample["points"] = sample["points"][:0]
        sample["lidar_present"] = False
        return sample


@register("corruption", "point_dropout")
class PointDropout(LidarCorruption):
    def corrupt(self, points, generator):
        drop = self.level([0.1, 0.25, 0.4, 0.6, 0.8])
        return points[torch.rand(len(points), generator=generator) >= drop]


@register("corruption", "beam_loss")
class BeamLoss(LidarCorruption):
    """Whole beams (rings) go dark: a random fraction of the rings present is removed."""

    def corrupt(self, points, generator):
        fraction = self.level([0.1, 0.2, 0.35, 0.5, 0.7])
        rings = _rings(points)
        present = torch.unique(rings)
        n_lost = int(round(fraction * len(present)))
        lost = present[torch.randperm(len(present), generator=generator)[:n_lost]]
        return points[~torch.isin(rings, lost)]


@register("corruption", "sparse_beams")
class SparseBeams(LidarCorruption):
    """A sparser sensor: only every s-th ring is kept (random phase)."""

    def corrupt(self, points, generator):
        stride = self.level([2, 3, 4, 6, 8])
        phase = int(torch.randint(stride, (1,), generator=generator))
        return points[_rings(points) % stride == phase]


@register("corruption", "crosstalk")
class Crosstalk(LidarCorruption):
    """Interference from another LiDAR: a fraction of returns gets a random range along its ray."""

    def corrupt(self, points, generator):
        fraction = self.level([0.01, 0.02, 0.04, 0.07, 0.1])
        hit = torch.rand(len(points), generator=generator) < fraction
        out = points.clone()
        xyz = out[hit, :3]
        rng = xyz.norm(dim=1, keepdim=True).clamp_min(1e-6)
        new_range = 1.0 + torch.rand(len(xyz), 1, generator=generator) * 79.0
        out[hit, :3] = xyz / rng * new_range
        out[hit, 3] = torch.rand(int(hit.sum()), generator=generator) * out[:, 3].max().clamp_min(1.0)
        return out
