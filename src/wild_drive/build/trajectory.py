"""Planning ground truth from a pose sequence (paper section IV-B): B-spline path, waypoints, velocity.

Poses are 4x4 transforms from each frame's vehicle frame into the sequence frame (the first scan's
vehicle frame, as in ORAD-3D's ``poses.txt``). The vehicle frame is X right, Y forward, Z up, so a
point expressed in the ego frame of frame i, ``R_i^T (p - t_i)``, has its x to the right and its y
ahead of the vehicle. All functions are pure and vectorised over frames.

Conventions (documented in the manifest's metadata too):
- the path is a cubic interpolating B-spline of the positions against time (``make_interp_spline``,
  degree ``min(3, N - 1)``), evaluated at ``t_i + h``; the ego frame is the frame's own pose;
- a horizon ``t_i + h`` past the last pose of the sequence is masked (False) and its waypoint is 0;
- the velocity is the ego-frame displacement over the last second divided by that second; where
  less than a second of path exists before the frame it uses the history there is, and it is
  exactly 0 at the path's first pose.
- the path may hold more poses than the frames (``poses.txt`` at 10 Hz with a tail past the last
  sensor frame): pass it as ``path``; the ego frames are always the frames' own poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TIME_TOL_S = 1e-6


@dataclass(frozen=True)
class PathSpline:
    """A continuous path p(t) (metres, sequence frame) fitted through the pose positions."""

    times_s: np.ndarray  # (N,) strictly increasing
    spline: object  # scipy BSpline, (M,) -> (M, 3)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(self.spline(np.asarray(t, dtype=float)))  # (M, 3)

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])


def fit_path(times_s: np.ndarray, positions: np.ndarray) -> PathSpline:
    """Interpolating B-spline of ``positions`` (N, 3) against ``times_s`` (N,), seconds."""
    from scipy.interpolate import make_interp_spline

    times_s = np.asarray(times_s, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if times_s.ndim != 1 or positions.shape != (len(times_s), 3):
        raise ValueError(f"fit_path: times {times_s.shape} and positions {positions.shape} must be (N,) and (N, 3)")
    if len(times_s) == 0:
        raise ValueError("fit_path: no poses")
    if np.any(np.diff(times_s) <= 0):
        raise ValueError("fit_path: timestamps must be strictly increasing")
    if len(times_s) == 1:  # a single pose: a constant path
        const = positions[0]
        return PathSpline(times_s, lambda t: np.broadcast_to(const, (np.size(t), 3)).copy())
    degree = min(3, len(times_s) - 1)
    return PathSpline(times_s, make_interp_spline(times_s, positions, k=degree, axis=0))


def to_ego(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Sequence-frame ``points`` (N, M, 3) into the ego frame of each pose (N, 4, 4) -> (N, M, 3)."""
    rot = poses[:, :3, :3]  # (N, 3, 3) vehicle -> sequence
    trans = poses[:, None, :3, 3]  # (N, 1, 3)
    return np.einsum("nji,nmj->nmi", rot, points - trans)  # R^T (p - t)


def future_points(
    poses: np.ndarray, times_s: np.ndarray, offsets_s: np.ndarray, path: PathSpline | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Ego-frame path points at ``t_i + offset`` for every frame i.

    poses (N, 4, 4), times_s (N,), offsets_s (T,) -> points (N, T, 2) [x right, y forward] metres,
    mask (N, T) bool (False where ``t_i + offset`` lies past the last pose; the point is then 0).
    """
    poses = np.asarray(poses, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    offsets_s = np.asarray(offsets_s, dtype=float)
    path = path if path is not None else fit_path(times_s, poses[:, :3, 3])
    query = times_s[:, None] + offsets_s[None, :]  # (N, T)
    mask = query <= path.end_s + TIME_TOL_S
    world = path(np.minimum(query, path.end_s).reshape(-1)).reshape(*query.shape, 3)  # (N, T, 3)
    ego = to_ego(poses, world)[..., :2]  # (N, T, 2)
    return np.where(mask[..., None], ego, 0.0), mask


def past_velocity(
    poses: np.ndarray, times_s: np.ndarray, window_s: float = 1.0, path: PathSpline | None = None
) -> np.ndarray:
    """Ego-frame velocity (N, 2) m/s over the last ``window_s`` seconds (shorter at the start, 0 at t_0)."""
    poses = np.asarray(poses, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    path = path if path is not None else fit_path(times_s, poses[:, :3, 3])
    window = np.clip(np.minimum(window_s, times_s - path.times_s[0]), 0.0, None)  # (N,)
    start = path(times_s - window)  # (N, 3)
    disp = np.einsum("nji,nj->ni", poses[:, :3, :3], poses[:, :3, 3] - start)[:, :2]  # R^T (p_i - p(t_i - w))
    safe = np.where(window > TIME_TOL_S, window, 1.0)
    return np.where((window > TIME_TOL_S)[:, None], disp / safe[:, None], 0.0)


def planning_targets(
    poses: np.ndarray,
    times_s: np.ndarray,
    horizons_s: tuple[float, ...],
    future_step_s: float,
    future_s: float,
    path: PathSpline | None = None,
) -> dict[str, np.ndarray]:
    """Everything the builder needs per frame from one sequence's poses.

    Returns waypoints (N, H, 2) + waypoint_mask (N, H) at ``horizons_s``; future (N, F, 2) +
    future_mask (N, F) at ``future_step_s, 2*future_step_s, ..., future_s`` (the dense future the
    action vocabulary and the trajectory set are built from); velocity (N, 2).
    """
    path = path if path is not None else fit_path(times_s, np.asarray(poses)[:, :3, 3])
    waypoints, waypoint_mask = future_points(poses, times_s, np.asarray(horizons_s), path)
    steps = np.arange(1, int(round(future_s / future_step_s)) + 1) * future_step_s
    future, future_mask = future_points(poses, times_s, steps, path)
    return {
        "waypoints": waypoints,
        "waypoint_mask": waypoint_mask,
        "future": future,
        "future_mask": future_mask,
        "velocity": past_velocity(poses, times_s, 1.0, path),
    }
