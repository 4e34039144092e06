"""Poses for a sequence: KISS-ICP over its LiDAR frames, or ``poses.txt``; their trajectory error.

KISS-ICP (``kiss_icp.kiss_icp.KissICP``) registers each scan, in the vehicle frame, against a local
map; ORAD-3D points carry no per-point time, so deskewing is off and the timestamps passed are
empty. The first pose is the identity: KISS-ICP's poses are "vehicle frame -> first scan's vehicle
frame", the convention of ``poses.txt``, so the two compare without alignment.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

DEFAULT_KISS = {
    "max_range": 100.0,
    "min_range": 2.0,
    "voxel_size": None,
    "max_points_per_voxel": 20,
    "max_num_iterations": 500,
    "convergence_criterion": 1e-4,
    "max_num_threads": 0,
}


def kiss_config(options: Mapping[str, Any] | None = None):
    """A ``KISSConfig`` from flat options (see ``DEFAULT_KISS``); deskew is always off."""
    from kiss_icp.config import load_config

    opts = {**DEFAULT_KISS, **dict(options or {})}
    unknown = sorted(set(opts) - set(DEFAULT_KISS))
    if unknown:
        raise ValueError(f"kiss_icp options {unknown} are unknown; known: {sorted(DEFAULT_KISS)}")
    config = load_config(None)
    config.data.max_range = float(opts["max_range"])
    config.data.min_range = float(opts["min_range"])
    config.data.deskew = False
    config.mapping.voxel_size = float(opts["voxel_size"]) if opts["voxel_size"] else config.data.max_range / 100.0
    config.mapping.max_points_per_voxel = int(opts["max_points_per_voxel"])
    config.registration.max_num_iterations = int(opts["max_num_iterations"])
    config.registration.convergence_criterion = float(opts["convergence_criterion"])
    config.registration.max_num_threads = int(opts["max_num_threads"])
    return config


def kiss_icp_poses(scans: Iterable[np.ndarray], options: Mapping[str, Any] | None = None) -> np.ndarray:
    """Register ``scans`` (each (N, >=3) vehicle-frame points) in order -> poses (M, 4, 4)."""
    from kiss_icp.kiss_icp import KissICP

    odometry = KissICP(kiss_config(options))
    poses = []
    no_times = np.empty(0)
    for scan in scans:
        odometry.register_frame(np.ascontiguousarray(scan[:, :3], dtype=np.float64), no_times)
        poses.append(odometry.last_pose.copy())
    return np.asarray(poses).reshape(-1, 4, 4)


def trajectory_error(reference: np.ndarray, estimate: np.ndarray) -> dict[str, float]:
    """Absolute trajectory error of ``estimate`` against ``reference`` (both (N, 4, 4), same frame).

    Both start at the identity, so no alignment is applied: ``ate_rmse_m`` is the RMS of the position
    differences, ``ate_max_m`` the largest one, ``rot_rmse_deg`` the RMS of the rotation angles of
    ``R_ref^T R_est``, ``drift_pct`` the final position error over the reference path length.
    """
    reference = np.asarray(reference, dtype=float)
    estimate = np.asarray(estimate, dtype=float)
    if reference.shape != estimate.shape or reference.ndim != 3:
        raise ValueError(f"trajectory_error: shapes {reference.shape} and {estimate.shape} differ")
    err = np.linalg.norm(reference[:, :3, 3] - estimate[:, :3, 3], axis=1)
    rel = np.einsum("nji,njk->nik", reference[:, :3, :3], estimate[:, :3, :3])
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    length = float(np.linalg.norm(np.diff(reference[:, :3, 3], axis=0), axis=1).sum())
    return {
        "ate_rmse_m": float(np.sqrt(np.mean(err**2))),
        "ate_max_m": float(err.max()),
        "rot_rmse_deg": float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2)))),
        "path_length_m": length,
        "drift_pct": float(100 * err[-1] / length) if length > 0 else 0.0,
        "frames": int(len(err)),
    }
