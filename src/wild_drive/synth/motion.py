"""Ego motion at 10 Hz along the track, caused by the scene.

- Speed follows the difficulty of the terrain a few metres ahead (easy > moderate > hard), the
  track's curvature (lateral acceleration limit) and slows near obstacles on the track.
- A partial blockage makes the vehicle swerve to the centre of the widest free gap beside it
  (cosine ramps in and out), so the lateral path is a function of where the obstacle stands.
- A blocked track (an obstacle spanning it, or impassable terrain) stops the vehicle a few metres
  before it; it stays stopped for the rest of the sequence.
Poses: world <- vehicle, vehicle frame X right, Y forward, Z up, origin at the LiDAR 1.7 m above
the ground; attitude (pitch, roll) from the smooth terrain under the wheelbase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .obstacles import Obstacle
from .terrain import SENSOR_HEIGHT_M, HeightField, Track

SHOULDER_M = 1.0  # the vehicle may leave the track by this much to pass an obstacle
MIN_GAP_M = 2.6  # free width a vehicle needs


@dataclass
class EgoPath:
    t: np.ndarray  # (T,) seconds
    s: np.ndarray  # (T,) arc length
    d: np.ndarray  # (T,) lateral offset, left positive
    v: np.ndarray  # (T,) m/s
    pose: np.ndarray  # (T, 4, 4) world <- vehicle
    s_stop: float | None


def free_gaps(intervals: np.ndarray, lo: float, hi: float) -> list[tuple[float, float]]:
    """Free sub-intervals of [lo, hi] outside the union of (K, 2) blocked intervals."""
    gaps, cursor = [], lo
    for a, b in sorted(map(tuple, intervals)):
        if a > cursor:
            gaps.append((cursor, min(a, hi)))
        cursor = max(cursor, b)
        if cursor >= hi:
            break
    if cursor < hi:
        gaps.append((cursor, hi))
    return [(a, b) for a, b in gaps if b > a]


def blocking_intervals(obstacles: list[Obstacle], s0: float, s1: float, half: float) -> np.ndarray:
    """(K, 2) lateral intervals of low parts overlapping [s0, s1] and the track + shoulders."""
    rows = [fp for ob in obstacles for fp in ob.low_footprint()]
    if not rows:
        return np.zeros((0, 2))
    fp = np.array(rows)
    keep = (fp[:, 1] >= s0) & (fp[:, 0] <= s1) & (fp[:, 3] >= -half - SHOULDER_M) & (fp[:, 2] <= half + SHOULDER_M)
    return fp[keep][:, 2:4]


def swerve_plan(track: Track, obstacles: list[Obstacle]) -> np.ndarray:
    """(S,) desired lateral offset along the centreline samples."""
    half = track.width / 2
    plan = np.zeros_like(track.s)
    weight = np.zeros_like(track.s)
    for ob in obstacles:
        if ob.role != "partial":
            continue
        fp = ob.low_footprint()
        s0, s1 = fp[:, 0].min(), fp[:, 1].max()
        gaps = free_gaps(blocking_intervals(obstacles, s0, s1, half), -half - SHOULDER_M, half + SHOULDER_M)
        gaps = [g for g in gaps if g[1] - g[0] >= MIN_GAP_M]
        if not gaps:
            continue
        a, b = max(gaps, key=lambda g: g[1] - g[0])
        target = float(np.clip((a + b) / 2, -half - 0.3, half + 0.3))
        ramp_in = np.clip((track.s - (s0 - 16)) / 12, 0, 1)
        ramp_out = np.clip(((s1 + 14) - track.s) / 10, 0, 1)
        w = 0.5 - 0.5 * np.cos(np.pi * np.minimum(ramp_in, ramp_out))
        plan += w * target
        weight = np.maximum(weight, w)
    return plan


def stop_point(track: Track, obstacles: list[Obstacle], impassable_from: float | None, gap_m: float) -> float | None:
    candidates = [ob.low_footprint()[:, 0].min() for ob in obstacles if ob.role == "block"]
    if impassable_from is not None:
        candidates.append(impassable_from)
    return min(candidates) - gap_m if candidates else None


def vehicle_rotation(theta: float, pitch: float, roll: float) -> np.ndarray:
    """World <- vehicle rotation: vehicle Y along heading theta (radians from +X), then pitch, roll."""
    from scipy.spatial.transform import Rotation

    return (
        Rotation.from_euler("z", theta - np.pi / 2) * Rotation.from_euler("x", pitch) * Rotation.from_euler("y", roll)
    ).as_matrix()


def simulate(
    track: Track,
    hf: HeightField,
    obstacles: list[Obstacle],
    rng: np.random.Generator,
    *,
    n_ticks: int,
    dt: float,
    speeds: dict[str, float],
    lateral_accel: float,
    stop_gap_m: float,
    impassable_from: float | None,
) -> EgoPath:
    plan = swerve_plan(track, obstacles)
    s_stop = stop_point(track, obstacles, impassable_from, stop_gap_m)
    partial_s = np.array([ob.s for ob in obstacles if ob.role == "partial"] + [1e9])
    curvature = np.abs(np.gradient(track.heading, track.ds))
    jitter = 1 + 0.06 * np.sin(np.arange(n_ticks) * dt * rng.uniform(0.2, 0.5) + rng.uniform(0, 6))
    s, v = 0.0, 0.8 * speeds[track.segment_at(4.0).difficulty]  # already rolling, as ORAD-3D clips of a drive
    ss, vs = np.zeros(n_ticks), np.zeros(n_ticks)
    for k in range(n_ticks):
        ss[k], vs[k] = s, v
        ahead = track.segment_at(s + 4.0).difficulty
        target = speeds.get(ahead, 0.0) * jitter[k]
        kappa = curvature[track.index(np.arange(s, s + 12, 1.0))].max()
        target = min(target, np.sqrt(lateral_accel / max(kappa, 1e-4)))
        if np.abs(partial_s - s - 5).min() < 14:
            target = min(target, 3.0)
        if s_stop is not None:
            target = min(target, np.sqrt(2 * 1.2 * max(s_stop - s, 0.0)))
        v = float(np.clip(target, v - 2.5 * dt, v + 1.0 * dt))
        if s_stop is not None and s >= s_stop - 0.05:
            v = 0.0
        s = s + v * dt
        if s_stop is not None:
            s = min(s, s_stop)
    d = np.interp(ss, track.s, plan)
    dd_ds = np.interp(ss, track.s, np.gradient(plan, track.ds))
    theta = track.heading_at(ss) + np.arctan(dd_ds)
    xy = track.point(ss, d)
    fwd = np.stack([np.cos(theta), np.sin(theta)], 1)
    left = np.stack([-np.sin(theta), np.cos(theta)], 1)
    zf = hf.height(*(xy + 1.4 * fwd).T, smooth=True)
    zb = hf.height(*(xy - 1.4 * fwd).T, smooth=True)
    zl = hf.height(*(xy + 0.8 * left).T, smooth=True)
    zr = hf.height(*(xy - 0.8 * left).T, smooth=True)
    pitch = np.arctan((zf - zb) / 2.8)
    roll = np.arctan((zl - zr) / 1.6)
    z = hf.height(xy[:, 0], xy[:, 1], smooth=True) + SENSOR_HEIGHT_M
    pose = np.tile(np.eye(4), (n_ticks, 1, 1))
    for k in range(n_ticks):
        pose[k, :3, :3] = vehicle_rotation(theta[k], pitch[k], roll[k])
    pose[:, :2, 3] = xy
    pose[:, 2, 3] = z
    return EgoPath(t=np.arange(n_ticks) * dt, s=ss, d=d, v=vs, pose=pose, s_stop=s_stop)
