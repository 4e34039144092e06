"""The paper's training augmentation: drop the camera or the LiDAR, p = 1/3 each (section III-D).

Outcomes, equally likely by default: LiDAR-only (camera dropped), camera-only (LiDAR dropped),
both kept. A dropped camera is a black image, a dropped LiDAR an empty cloud; the sample records
``camera_present`` / ``lidar_present`` and ``availability`` (the router's phase-2 target, see
``availability_label``). A modality already missing stays missing and is never the one kept alone
(if only one is present, nothing is dropped).
"""

from __future__ import annotations

import torch

from wild_drive.data.corruptions.base import availability_label, seeded_generator


class ModalityDrop:
    def __init__(self, *, p_drop_camera: float = 1 / 3, p_drop_lidar: float = 1 / 3) -> None:
        if p_drop_camera < 0 or p_drop_lidar < 0 or p_drop_camera + p_drop_lidar > 1:
            raise ValueError(
                f"ModalityDrop: probabilities {p_drop_camera}, {p_drop_lidar} must be >= 0 and sum to <= 1"
            )
        self.p_drop_camera = p_drop_camera
        self.p_drop_lidar = p_drop_lidar

    def __call__(self, sample: dict, *, seed: int) -> dict:
        out = dict(sample)
        camera, lidar = bool(out.get("camera_present", True)), bool(out.get("lidar_present", True))
        if camera and lidar:
            u = float(torch.rand(1, generator=seeded_generator(seed)))
            if u < self.p_drop_camera:
                camera = False
                out["image"] = torch.zeros_like(out["image"])
            elif u < self.p_drop_camera + self.p_drop_lidar:
                lidar = False
                out["points"] = out["points"][:0]
        out["camera_present"], out["lidar_present"] = camera, lidar
        out["availability"] = availability_label(camera, lidar) if (camera or lidar) else -1
        return out

    def __repr__(self) -> str:
        return f"ModalityDrop(p_drop_camera={self.p_drop_camera:.3f}, p_drop_lidar={self.p_drop_lidar:.3f})"
