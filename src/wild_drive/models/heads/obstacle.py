"""``obstacle_head`` ``cells``: which LiDAR BEV cell holds the labelled obstacle, a dense auxiliary target.

A linear layer reads each BEV token and gives its logit; one more logit, from the mean BEV token, stands
for "no obstacle". The loss (``L_obstacle``) is the cross-entropy of their softmax against
:func:`.obstacle_targets.location_targets` (a Gaussian around the obstacle of ``labels/<ts>.json``,
:mod:`wild_drive.data.obstacle_location`), over the samples that have a location and LiDAR. The caption's
obstacle direction and distance are bins of that location; a frame-level slot loss says them once per frame,
this says where the obstacle is, so the encoder learns to find it. Not in the paper (an auxiliary target of
the synthetic world, which alone writes the locations).

``cells_roles`` adds ``L_roles``: a second linear layer classifies each BEV token as holding no obstacle, one on the
corridor, one beside it (within 3 m of the track edge) or one that does not count (:func:`.obstacle_targets.role_targets`
on ``labels/<ts>.json``'s ``obstacles_ahead``). The chosen obstacle is the corridor's nearest, else the nearest beside
the track; one target per frame says which that is, this says it of every obstacle in view, so the encoder learns the
rule rather than the training frames' answers. Also not in the paper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from wild_drive.registry import register

from .obstacle_targets import decode_locations, location_targets, role_targets

if TYPE_CHECKING:
    from wild_drive.batch import Batch
    from wild_drive.models.scene import SceneFeatures


def samples_with(batch: "Batch", scene: "SceneFeatures", key: str, present: str) -> torch.Tensor | None:
    """``(B,)`` bool: the samples whose ``batch.extras[key]`` target is there (``extras[present]``) and that have
    LiDAR; None when the batch carries no such target or no sample has both."""
    if key not in batch.extras:
        return None
    use = batch.extras[present].to(scene.lidar_tokens.device) & scene.lidar_present  # (B,)
    return use if bool(use.any()) else None


class ObstacleHead(nn.Module):
    """Base class of the ``obstacle_head`` kind: ``forward(scene)`` -> ``(B, H_l * W_l + 1)`` logits,
    ``loss(scene, batch)``, ``locate(scene)`` -> ``(B, 2)`` x, y (NaN: no obstacle)."""

    def forward(self, scene: "SceneFeatures") -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def locate(self, scene: "SceneFeatures") -> torch.Tensor:
        return decode_locations(self(scene).float(), scene.point_cloud_range, scene.bev_cell, scene.lidar_grid)


@register("obstacle_head", "cells")
class ObstacleCells(ObstacleHead):
    def __init__(self, *, in_dim: int, sigma: float = 1.0) -> None:
        super().__init__()
        if sigma <= 0:
            raise ValueError(f"obstacle_head cells: sigma must be > 0 cells, got {sigma}")
        self.sigma = float(sigma)
        self.cells = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, 1))
        self.nothing = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, 1))

    def forward(self, scene: "SceneFeatures") -> torch.Tensor:
        if not scene.num_lidar:
            raise ValueError("obstacle_head cells reads the LiDAR BEV tokens: the model has no LiDAR encoder")
        tokens = scene.lidar_tokens  # (B, N_l, D)
        return torch.cat((self.cells(tokens)[..., 0], self.nothing(tokens.mean(1))), dim=1)  # (B, N_l + 1)

    def loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:
        """Mean soft-target cross-entropy; None when no sample of the batch has a location and LiDAR."""
        use = samples_with(batch, scene, "obstacle_xy", "obstacle_present")  # (B,) or None
        if use is None:
            return None
        target = location_targets(
            batch.extras["obstacle_xy"].to(use.device),
            scene.point_cloud_range,
            scene.bev_cell,
            scene.lidar_grid,
            self.sigma,
        )  # (B, N_l + 1)
        log_p = self(scene).float().log_softmax(1)
        return -(target * log_p).sum(1)[use].mean()


@register("obstacle_head", "cells_roles")
class ObstacleCellsRoles(ObstacleCells):
    """``cells`` plus ``L_roles`` (weight ``role_weight``): the cross-entropy of each BEV token's 4-way role
    (none, corridor, beside, off), the cells holding an obstacle weighted 1 and the empty ones ``empty_weight``."""

    ROLES = 4

    def __init__(self, *, in_dim: int, sigma: float = 1.0, role_weight: float = 1.0, empty_weight: float = 0.1) -> None:
        super().__init__(in_dim=in_dim, sigma=sigma)
        if role_weight < 0 or not 0 < empty_weight <= 1:
            raise ValueError(
                f"obstacle_head cells_roles: role_weight must be >= 0 and empty_weight in (0, 1], "
                f"got {role_weight} / {empty_weight}"
            )
        self.role_weight, self.empty_weight = float(role_weight), float(empty_weight)
        self.roles = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, self.ROLES))

    def role_logits(self, scene: "SceneFeatures") -> torch.Tensor:
        """``(B, N_l, 4)`` logits of each BEV token's role."""
        if not scene.num_lidar:
            raise ValueError("obstacle_head cells_roles reads the LiDAR BEV tokens: the model has no LiDAR encoder")
        return self.roles(scene.lidar_tokens)

    def role_loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:
        """Weighted mean cross-entropy over the cells of the samples with listed obstacles and LiDAR; None if none."""
        use = samples_with(batch, scene, "obstacle_roles", "obstacle_roles_present")  # (B,) or None
        if use is None:
            return None
        target = role_targets(
            batch.extras["obstacle_roles"].to(use.device), scene.point_cloud_range, scene.bev_cell, scene.lidar_grid
        )[use]  # (B', N_l)
        ce = nn.functional.cross_entropy(
            self.role_logits(scene)[use].float().flatten(0, 1), target.flatten(), reduction="none"
        )  # (B' * N_l,)
        weight = torch.where(target.flatten() > 0, 1.0, self.empty_weight)
        return (ce * weight).sum() / weight.sum()

    def loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:
        """``L_obstacle + role_weight * L_roles`` (either alone where the batch has only its target)."""
        cells, roles = super().loss(scene, batch), self.role_loss(scene, batch)
        if roles is None:
            return cells
        return self.role_weight * roles if cells is None else cells + self.role_weight * roles
