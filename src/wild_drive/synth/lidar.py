"""A spinning 40-beam LiDAR with Pandar40P-like vertical angles, cast against the same scene.

Rays are generated in the raw LiDAR frame (X left, Y backward, Z up; azimuth from raw +X) and
rotated into the vehicle frame by ``lidar_R``. Each return carries intensity from the surface's
reflectivity and the incidence angle (0-255, like Pandar's) and its ring index (0 = the top beam,
+15 deg; 39 = the bottom beam, -25 deg). Weather: range cap, dropouts, clutter (see weather.py);
illumination has no effect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wild_drive.data.orad3d.calib import Calibration

from . import materials
from .raycast import Parts, cast, distance_schedule
from .terrain import HeightField
from .weather import LIDAR_WEATHER

MIN_RANGE_M = 0.8
RANGE_NOISE_M = 0.02


def pandar40p_elevations() -> np.ndarray:
    """(40,) degrees, top to bottom: 1 deg spacing at the ends, 1/3 deg between +2 and -6."""
    top = [15.0, 11.0, 8.0, 5.0, 3.0, 2.0]
    fine = list(np.round(np.arange(5, -19, -1) / 3.0, 3))  # 1.667 .. -6.0
    low = [-7.0, -8.0, -9.0, -10.0, -11.0, -12.0, -13.0, -14.0, -19.0, -25.0]
    elev = np.array(top + fine + low)
    assert elev.size == 40 and np.all(np.diff(elev) < 0)
    return elev


@dataclass
class LidarScan:
    points_raw: np.ndarray  # (N, 5) float32 x, y, z, intensity, ring in the raw LiDAR frame
    obstacle: np.ndarray  # (N,) int32 obstacle index; -1 terrain; -2 weather clutter


def beam_directions(azimuth_res_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, 3) unit directions in the raw LiDAR frame and (R,) ring index."""
    elev = np.radians(pandar40p_elevations())
    az = np.radians(np.arange(0.0, 360.0, azimuth_res_deg))
    E, A = np.meshgrid(elev, az, indexing="ij")  # (40, A)
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    ring = np.repeat(np.arange(40), len(az))
    return dirs, ring


def scan(
    *,
    hf: HeightField,
    parts: Parts,
    calib: Calibration,
    pose: np.ndarray,
    weather: str,
    azimuth_res_deg: float,
    max_range_m: float,
    rng: np.random.Generator,
) -> LidarScan:
    lw = LIDAR_WEATHER[weather]
    dirs_raw, ring = beam_directions(azimuth_res_deg)
    R, t = pose[:3, :3], pose[:3, 3]
    dirs = dirs_raw @ calib.lidar_R.T @ R.T  # raw -> vehicle -> world
    origin = R @ calib.lidar_T + t
    reach = min(max_range_m, lw.max_range_m)
    schedule = distance_schedule(0.5, reach, 0.15, 0.03)
    hit = cast(origin, dirs, hf, parts, reach, schedule)
    t_hit = hit.t.copy()
    # Weather: a soft range cap, dropouts, clutter in front of the surface.
    cap = reach * rng.uniform(0.85, 1.0, len(t_hit))
    t_hit[t_hit > cap] = np.inf
    t_hit[rng.random(len(t_hit)) < lw.dropout] = np.inf
    p = origin + np.where(np.isfinite(t_hit), t_hit, 0)[:, None] * dirs
    terrain = hit.part < 0
    refl = np.empty(len(t_hit))
    if terrain.any():
        mat = hf.lookup("material", p[terrain, 0], p[terrain, 1]).astype(int)
        sev = hf.lookup("severity", p[terrain, 0], p[terrain, 1])
        refl[terrain] = materials.table("reflectivity")[mat] * (1 - 0.2 * sev)
    refl[~terrain] = parts.reflectivity[hit.part[~terrain]]
    cos_inc = np.abs((dirs * hit.normal).sum(1))
    intensity = 255 * refl * (0.2 + 0.8 * cos_inc) * lw.intensity_scale + rng.normal(0, 2.0, len(t_hit))
    obstacle = np.where(terrain, -1, parts.obstacle[np.maximum(hit.part, 0)])
    if lw.clutter > 0:
        clutter = rng.random(len(t_hit)) < lw.clutter
        t_c = rng.uniform(*lw.clutter_range_m, len(t_hit))
        clutter &= t_c < t_hit
        t_hit = np.where(clutter, t_c, t_hit)
        intensity = np.where(clutter, rng.uniform(*lw.clutter_intensity, len(t_hit)), intensity)
        obstacle = np.where(clutter, -2, obstacle)
    keep = np.isfinite(t_hit) & (t_hit > MIN_RANGE_M)
    rng_m = t_hit[keep] + rng.normal(0, RANGE_NOISE_M, int(keep.sum()))
    xyz = dirs_raw[keep] * rng_m[:, None]
    pts = np.concatenate([xyz, np.clip(np.round(intensity[keep]), 0, 255)[:, None], ring[keep, None]], 1)
    return LidarScan(pts.astype(np.float32), obstacle[keep].astype(np.int32))
