"""Which obstacles a frame's sensors show: the rule an annotator looking at the camera and the LiDAR applies.

An obstacle is shown when the LiDAR has ``MIN_RETURNS`` returns on it, or the camera pixels of it that are lit and
not lost in haze cover ``MIN_IMAGE_SHARE`` of the image (20 pixels at 256 x 144): lit pixels nearer than the
weather's visibility (fog: 30 m) and, in darkness, within the headlights' reach. The obstacle slots answer only shown obstacles (``wild_drive.synth.labels``).
"""

from __future__ import annotations

import numpy as np

from .camera import CameraFrame
from .lidar import LidarScan
from .weather import CAMERA_WEATHER

MIN_RETURNS = 5
MIN_IMAGE_SHARE = 5e-4
HEADLIGHT_REACH_M = 15.0


def shown_obstacles(camera: CameraFrame, lidar: LidarScan, weather: str, illumination: str) -> set[int]:
    """Indices of the obstacles that the frame's LiDAR or camera shows."""
    ids, counts = np.unique(lidar.obstacle[lidar.obstacle >= 0], return_counts=True)
    shown = set(ids[counts >= MIN_RETURNS].tolist())
    reach = CAMERA_WEATHER[weather].visibility_m
    if illumination == "darkness":
        reach = min(reach, HEADLIGHT_REACH_M)
    visible = (camera.obstacle >= 0) & (camera.depth < reach)
    ids, counts = np.unique(camera.obstacle[visible], return_counts=True)
    return shown | set(ids[counts >= MIN_IMAGE_SHARE * camera.obstacle.size].tolist())
