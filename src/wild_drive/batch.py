"""The one batch type every model component consumes.

Built by ``wild_drive.data`` (dataset + collate) from OR-C2P samples; read by encoders (image,
points), bridges (calibration, modality availability), the LLM (captions) and planners (waypoints).
Frames: vehicle frame X right, Y forward, Z up, metres (ORAD-3D's convention).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

# The caption's slots, in the fixed order of the five OR-C2P tasks (paper section IV-A).
TASKS = ("weather", "drivable", "terrain", "obstacle", "suggestion")
SLOTS = (
    "weather",
    "illumination",  # weather task
    "availability",
    "free_space",  # drivable area task
    "terrain",
    "difficulty",  # terrain traversability task
    "obstacle",
    "obstacle_direction",
    "obstacle_distance",  # obstacle detection task ("none" when absent)
    "action",  # driving suggestion task
)
ACTIONS = ("go_straight", "turn_left", "turn_right", "stop")
HORIZONS_S = (1.0, 2.0, 5.0, 10.0)  # planning ground-truth horizons, seconds


@dataclass
class Batch:
    image: "torch.Tensor"  # (B, 3, H, W) float32 RGB in [0, 1]
    points: "torch.Tensor"  # (B, N, 4) float32 x, y, z, intensity, vehicle frame, zero-padded
    points_mask: "torch.Tensor"  # (B, N) bool, True for real points
    cam_K: "torch.Tensor"  # (B, 3, 3) intrinsics at the image's resolution
    cam_RT: "torch.Tensor"  # (B, 4, 4) vehicle -> camera
    camera_present: "torch.Tensor"  # (B,) bool; False when the camera is dropped or has failed
    lidar_present: "torch.Tensor"  # (B,) bool; False when the LiDAR is dropped or has failed
    waypoints: "torch.Tensor"  # (B, T, 2) ego-frame [x, y] metres at HORIZONS_S
    waypoint_mask: "torch.Tensor"  # (B, T) bool, False where the sequence ends before the horizon
    velocity: "torch.Tensor"  # (B, 2) ego-frame velocity m/s over the last second (constant-velocity baseline)
    action: "torch.Tensor"  # (B,) long index into ACTIONS
    caption: list[str]  # target answer: the five task answers in TASKS order
    labels: list[dict[str, str]]  # canonical slot values (SLOTS keys) per sample
    sequence: list[str]
    timestamp: list[int]  # 13-digit millisecond stamps
    weather: list[str]
    illumination: list[str]
    extras: dict[str, Any] = field(default_factory=dict)  # plugin-specific additions

    @property
    def size(self) -> int:
        return int(self.image.shape[0])

    def to(self, device: Any) -> "Batch":
        """A copy with every tensor moved to ``device`` (lists and extras' non-tensors kept)."""
        import torch

        moved = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, torch.Tensor):
                value = value.to(device, non_blocking=True)
            elif f.name == "extras":
                value = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in value.items()}
            moved[f.name] = value
        return Batch(**moved)
