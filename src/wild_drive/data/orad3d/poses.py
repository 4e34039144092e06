"""``poses.txt``: ``timestamp,x,y,z,roll,pitch,yaw`` per line, metres and degrees, Euler ``xyz``.

Poses are vehicle -> first-scan vehicle frame (identity at the first scan). Tolerance (not
confirmed by a file): an optional header line is skipped, but only one of seven names (``timestamp,x,y,...``):
a first line with numbers and garbage is an error like any other;
fields may be separated by commas and/or whitespace. Rows must be strictly increasing in time.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .errors import PoseError, TimestampError


def pose_matrix(xyz_rpy: np.ndarray) -> np.ndarray:
    """(7,) or (6,) [x, y, z, roll, pitch, yaw] (degrees) -> (4, 4)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", xyz_rpy[3:6], degrees=True).as_matrix()
    T[:3, 3] = xyz_rpy[:3]
    return T


def matrix_to_xyz_rpy(T: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)])


def read_poses(path: Path | str) -> dict[int, np.ndarray]:
    """ts -> (4, 4) for every row of the file, in file order (strictly increasing)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PoseError(path, f"unreadable poses file ({exc})") from None
    poses: dict[int, np.ndarray] = {}
    last = None
    for lineno, line in enumerate(text.splitlines(), 1):
        fields = [f for f in re.split(r"[,\s]+", line.strip()) if f]
        if not fields:
            continue
        if lineno == 1 and len(fields) == 7 and all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", f) for f in fields):
            continue  # header: seven names
        if len(fields) != 7:
            raise PoseError(
                path, f"line {lineno} has {len(fields)} fields, expected 7 (timestamp,x,y,z,roll,pitch,yaw)"
            )
        try:
            ts = int(float(fields[0]))
            vals = np.array([float(v) for v in fields[1:]])
        except ValueError:
            raise PoseError(path, f"line {lineno} holds a value that is not a number: {line.strip()[:80]!r}") from None
        if not np.isfinite(vals).all():
            raise PoseError(path, f"line {lineno} holds NaN or inf")
        if last is not None and ts == last:
            raise TimestampError(path, f"duplicate timestamp {ts} (line {lineno})")
        if last is not None and ts < last:
            raise TimestampError(path, f"timestamps not increasing: {ts} after {last} (line {lineno})")
        last = ts
        poses[ts] = pose_matrix(vals)
    if not poses:
        raise PoseError(path, "no poses in file")
    return poses


def write_poses(path: Path | str, poses: dict[int, np.ndarray]) -> None:
    rows = []
    for ts in sorted(poses):
        v = matrix_to_xyz_rpy(poses[ts])
        rows.append(f"{ts}," + ",".join(f"{x:.6f}" for x in v))
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")
