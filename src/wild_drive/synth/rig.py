"""The sensor rig: ORAD-3D-like calibration (intrinsics scaled from fx ~1488 at 1280x720)."""

from __future__ import annotations

import numpy as np

from wild_drive.data.orad3d.calib import Calibration

# Measured on the real ORFD sample (calib/1623721491895.txt) at 1280x720.
REAL_K = np.array([[1487.752825, 0.0, 625.011716], [0.0, 1471.063437, 376.483801], [0.0, 0.0, 1.0]])
REAL_SIZE = (1280, 720)
CAMERA_CENTRE_M = np.array([0.0, -0.07, 0.15])  # in the vehicle frame, from inv(cam_RT) of the sample


def scaled_intrinsics(width: int, height: int) -> np.ndarray:
    K = REAL_K.copy()
    K[0] *= width / REAL_SIZE[0]
    K[1] *= height / REAL_SIZE[1]
    K[2] = (0, 0, 1)
    return K


def _rot(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def make_calibration(width: int, height: int, rng: np.random.Generator) -> Calibration:
    """A per-sequence rig: camera pitched down 4.5-6.5 deg (the sample: 6.6), LiDAR mounted turned
    ~180 deg about Z (raw X left, Y backward) with a few degrees of tilt, ``lidar_T`` zero."""
    pitch = rng.uniform(4.5, 6.5)
    base = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # vehicle -> camera axes (x right, y down, z fwd)
    R = _rot("x", pitch) @ base
    R = _rot("xyz", rng.normal(0, 0.4, 3).tolist()) @ R
    RT = np.eye(4)
    RT[:3, :3] = R
    RT[:3, 3] = -R @ (CAMERA_CENTRE_M + rng.normal(0, 0.01, 3))
    lidar_R = _rot("z", 180 + rng.uniform(-5, 5)) @ _rot("xy", rng.uniform(-3, 3, 2).tolist())
    return Calibration(cam_K=scaled_intrinsics(width, height), cam_RT=RT, lidar_R=lidar_R, lidar_T=np.zeros(3))
