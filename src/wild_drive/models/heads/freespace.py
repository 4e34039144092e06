"""``freespace_head`` ``cells``: the road fraction of each encoder cell, a dense auxiliary target (``L_freespace``).

A linear layer per modality reads each camera token (and each LiDAR BEV token) and predicts, as a logit,
how much of its cell is road in the frame's ``gt_image`` mask (ORFD / ORAD-3D's free-space ground truth;
the targets come from :mod:`.freespace_targets`); the loss is the binary cross-entropy against that
fraction, over the samples that have a mask and the modality present. The caption slots name whether the
drivable area ahead is blocked and where it is free; a frame-level slot loss says so once per frame, this
says it for every cell, so the encoders learn where the track and what stands on it are from the same
frames. Not in the paper (an auxiliary of the CPU default).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn
from torch.nn import functional as F

from wild_drive.registry import register

from .freespace_targets import bev_cell_targets, camera_cell_targets

if TYPE_CHECKING:
    from wild_drive.batch import Batch
    from wild_drive.models.scene import SceneFeatures


def _masked_bce(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor | None:
    """Mean BCE over the cells with ``weight`` True; None when there is none."""
    if not bool(weight.any()):
        return None
    return F.binary_cross_entropy_with_logits(logits.float()[weight], target.float()[weight])


class FreespaceHead(nn.Module):
    """Base class of the ``freespace_head`` kind: ``forward(scene)`` -> road logits per grid, ``loss(scene, batch)``."""

    def forward(self, scene: "SceneFeatures") -> dict[str, torch.Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:  # pragma: no cover - abstract
        raise NotImplementedError


@register("freespace_head", "cells")
class FreespaceCells(FreespaceHead):
    def __init__(self, *, in_dim: int, camera: bool = True, lidar: bool = True) -> None:
        super().__init__()
        if not (camera or lidar):
            raise ValueError("freespace_head cells: at least one of camera / lidar must be true")
        self.camera = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, 1)) if camera else None
        self.lidar = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, 1)) if lidar else None

    def forward(self, scene: "SceneFeatures") -> dict[str, torch.Tensor]:
        """Road logits per cell: ``camera`` (B, H_c, W_c) and ``lidar`` (B, H_l, W_l), for the modalities it has."""
        out = {}
        if self.camera is not None and scene.num_camera:
            out["camera"] = self.camera(scene.camera_tokens)[..., 0].reshape(-1, *scene.camera_grid)
        if self.lidar is not None and scene.num_lidar:
            out["lidar"] = self.lidar(scene.lidar_tokens)[..., 0].reshape(-1, *scene.lidar_grid)
        return out

    def loss(self, scene: "SceneFeatures", batch: "Batch") -> torch.Tensor | None:
        """Mean over the modalities of the masked BCE; None when the batch has no free-space mask."""
        if "freespace" not in batch.extras:
            return None
        freespace = batch.extras["freespace"].to(scene.lidar_tokens.device)  # (B, H, W)
        present = batch.extras["freespace_present"].to(freespace.device)  # (B,)
        logits = self(scene)
        terms = []
        if "camera" in logits:
            target = camera_cell_targets(freespace, scene.camera_grid, scene.camera_stride)  # (B, H_c, W_c)
            weight = (present & scene.camera_present)[:, None, None].expand_as(target)
            terms.append(_masked_bce(logits["camera"], target, weight))
        if "lidar" in logits:
            target, counted = bev_cell_targets(
                batch.points.to(freespace.device),
                batch.points_mask.to(freespace.device),
                freespace,
                scene.cam_K,
                scene.cam_RT,
                scene.point_cloud_range,
                scene.bev_cell,
                scene.lidar_grid,
            )  # (B, H_l, W_l) x 2
            weight = counted & (present & scene.lidar_present)[:, None, None]
            terms.append(_masked_bce(logits["lidar"], target, weight))
        terms = [t for t in terms if t is not None]
        return torch.stack(terms).mean() if terms else None
