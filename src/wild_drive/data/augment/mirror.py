"""``mirror``: the scene reflected left <-> right, sensors, calibration, trajectory and answers together.

The vehicle frame is X right, Y forward, Z up, so the reflection is ``x -> -x``: the LiDAR points, the
waypoints, the velocity and the obstacles' locations (when read) change the sign of x; the image (and its
free-space mask) is flipped horizontally and the calibration follows so that the flipped image still shows
the reflected points where they project (:func:`mirror_calibration`); the slots that name a side swap it
(:func:`mirror_labels`: free space, obstacle direction, action) and the caption is rendered again from the
swapped labels. Weather, light, terrain, obstacle class and distance do not change. Not in the paper: an
augmentation for small training sets (the embedded default).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from wild_drive.batch import ACTIONS
from wild_drive.data.corruptions.base import seeded_generator

SIDE_SLOTS = ("free_space", "obstacle_direction", "action")
_SWAP = {"left": "right", "right": "left"}


def mirror_value(value: str) -> str:
    """``front_left`` -> ``front_right``, ``turn_right`` -> ``turn_left``, ``front`` -> ``front``."""
    return "_".join(_SWAP.get(part, part) for part in value.split("_"))


def mirror_labels(labels: Mapping[str, str]) -> dict[str, str]:
    return {slot: mirror_value(value) if slot in SIDE_SLOTS else value for slot, value in labels.items()}


def mirror_calibration(cam_K: np.ndarray, cam_RT: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Intrinsics and vehicle -> camera extrinsics for the horizontally flipped image of the scene reflected
    in the vehicle's x = 0 plane.

    Pixel ``i`` spans ``[i, i + 1)`` (the projection convention of ``wild_drive.models.scene``), so the
    flip takes column ``u`` to ``width - u``. A reflected point ``F_v X`` has camera coordinates
    ``F_c RT X`` (``F`` negates x in each frame), which ``K' = P K F_c`` projects to ``width - u``:
    ``RT' = F_c RT F_v``, ``K'`` = K with ``cx -> width - cx`` and the skew negated.
    """
    flip3 = np.diag([-1.0, 1.0, 1.0])
    flip4 = np.diag([-1.0, 1.0, 1.0, 1.0])
    columns = np.array([[-1.0, 0.0, float(width)], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # u -> width - u
    return columns @ np.asarray(cam_K, dtype=np.float64) @ flip3, flip4 @ np.asarray(cam_RT, dtype=np.float64) @ flip4


class Mirror:
    """Reflect a sample with probability ``p`` (decided by the seed, so an epoch's choice is reproducible)."""

    def __init__(self, *, p: float = 0.5) -> None:
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"mirror: p must be in [0, 1], got {p}")
        self.p = float(p)

    def __call__(self, sample: dict, *, seed: int) -> dict:
        from wild_drive.build.qa import render_caption

        if float(torch.rand(1, generator=seeded_generator(seed))) >= self.p:
            return sample
        out = dict(sample)
        out["image"] = sample["image"].flip(-1)  # (3, H, W)
        if sample.get("freespace") is not None:
            out["freespace"] = sample["freespace"].flip(-1)  # (H, W)
        points = sample["points"].clone()  # (N, 5) x, y, z, intensity, ring
        points[:, 0] = -points[:, 0]
        out["points"] = points
        cam_K, cam_RT = mirror_calibration(
            sample["cam_K"].numpy(), sample["cam_RT"].numpy(), width=sample["image"].shape[-1]
        )
        out["cam_K"] = torch.as_tensor(cam_K, dtype=sample["cam_K"].dtype)
        out["cam_RT"] = torch.as_tensor(cam_RT, dtype=sample["cam_RT"].dtype)
        for key in (
            "waypoints",
            "velocity",
            "obstacle_xy",
            "obstacle_roles",
        ):  # (T, 2), (2,), (2,), (K, 3) [x right, y forward, ...]
            if sample.get(key) is None:
                continue
            value = sample[key].clone()
            value[..., 0] = -value[..., 0]
            out[key] = value
        labels = mirror_labels(sample["labels"])
        out["labels"] = labels
        if "action" in labels:
            out["action"] = ACTIONS.index(labels["action"])
        out["caption"] = render_caption(labels)
        out["mirrored"] = not sample.get("mirrored", False)  # the state an encoder token cache looks up
        return out

    def __repr__(self) -> str:
        return f"Mirror(p={self.p})"
