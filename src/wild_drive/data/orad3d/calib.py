"""Per-frame calibration files (``calib/<ts>.txt``): parse, validate, write.

Format (one key per line, whitespace-separated floats, row-major)::

    cam_K: fx 0 cx 0 fy cy 0 0 1      # 3x3 intrinsics
    cam_RT: 16 floats                  # 4x4 vehicle -> camera
    lidar_R: 9 floats                  # 3x3 raw lidar -> vehicle
    lidar_T: 0 0 0                     # raw lidar -> vehicle translation

Tolerance (ORAD-3D / ORFD facts not confirmed by a file, see the format notes): keys may be
followed by ``:`` or ``=`` and surrounded by spaces; unknown keys are ignored; ``lidar_T`` may be
absent (it is zero in every known file) and then reads as zeros. ``lidar_R`` is printed with six
digits in the real files, so rotations are accepted up to 1e-3 from orthonormal.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CalibrationError

_SIZES = {"cam_K": 9, "cam_RT": 16, "lidar_R": 9, "lidar_T": 3}
_REQUIRED = ("cam_K", "cam_RT", "lidar_R")
_ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class Calibration:
    cam_K: np.ndarray  # (3, 3)
    cam_RT: np.ndarray  # (4, 4) vehicle -> camera
    lidar_R: np.ndarray  # (3, 3) raw lidar -> vehicle
    lidar_T: np.ndarray  # (3,)

    def lidar_to_vehicle(self, xyz: np.ndarray) -> np.ndarray:
        """(N, 3) raw LiDAR frame -> (N, 3) vehicle frame."""
        return xyz @ self.lidar_R.T + self.lidar_T

    def vehicle_to_lidar(self, xyz: np.ndarray) -> np.ndarray:
        return (xyz - self.lidar_T) @ self.lidar_R


def _check_rotation(path: Path, key: str, R: np.ndarray) -> None:
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > _ROTATION_TOL or np.linalg.det(R) < 0:
        raise CalibrationError(path, f"{key} is not a rotation (|R R^T - I| = {err:.2g}, det = {np.linalg.det(R):.3f})")


def parse_calibration(text: str, path: Path | str) -> Calibration:
    path = Path(path)
    values: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        match = re.match(r"^([A-Za-z_]\w*)\s*[:=]?\s*(.*)$", line)
        if match is None:
            raise CalibrationError(path, f"line {lineno} is not 'key: floats': {line[:60]!r}")
        key, rest = match.groups()
        if key not in _SIZES:
            continue
        try:
            floats = np.array([float(v) for v in rest.replace(",", " ").split()], dtype=np.float64)
        except ValueError:
            raise CalibrationError(
                path, f"{key} (line {lineno}) holds a value that is not a number: {rest[:60]!r}"
            ) from None
        if floats.size != _SIZES[key]:
            raise CalibrationError(path, f"{key} (line {lineno}) has {floats.size} values, expected {_SIZES[key]}")
        if not np.isfinite(floats).all():
            raise CalibrationError(path, f"{key} (line {lineno}) holds NaN or inf")
        values[key] = floats
    for key in _REQUIRED:
        if key not in values:
            raise CalibrationError(path, f"missing key {key} (found: {sorted(values) or 'none'})")
    K = values["cam_K"].reshape(3, 3)
    RT = values["cam_RT"].reshape(4, 4)
    lidar_R = values["lidar_R"].reshape(3, 3)
    lidar_T = values.get("lidar_T", np.zeros(3))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1], atol=1e-6):
        raise CalibrationError(
            path, f"cam_K is not an intrinsics matrix (fx={K[0, 0]}, fy={K[1, 1]}, last row {K[2].tolist()})"
        )
    if not np.allclose(RT[3], [0, 0, 0, 1], atol=1e-6):
        raise CalibrationError(path, f"cam_RT's last row is {RT[3].tolist()}, expected [0, 0, 0, 1]")
    _check_rotation(path, "cam_RT[:3, :3]", RT[:3, :3])
    _check_rotation(path, "lidar_R", lidar_R)
    return Calibration(cam_K=K, cam_RT=RT, lidar_R=lidar_R, lidar_T=lidar_T)


def read_calibration(path: Path | str) -> Calibration:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(path, f"unreadable calibration file ({exc})") from None
    return parse_calibration(text, path)


def format_calibration(calib: Calibration) -> str:
    def row(key: str, m: np.ndarray) -> str:
        return f"{key}: " + " ".join(repr(float(v)) for v in np.asarray(m).ravel()) + " \n"

    return (
        row("cam_K", calib.cam_K)
        + row("cam_RT", calib.cam_RT)
        + row("lidar_R", calib.lidar_R)
        + "lidar_T: "
        + " ".join(f"{float(v):g}" for v in calib.lidar_T)
    )


def write_calibration(path: Path | str, calib: Calibration) -> None:
    Path(path).write_text(format_calibration(calib), encoding="utf-8")
