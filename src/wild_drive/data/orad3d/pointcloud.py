"""Point cloud files: ``lidar_data/<ts>.bin`` (float32 x5: x, y, z, intensity, ring) and ASCII PCD.

Tolerance: a PCD may be ``DATA ascii`` or ``DATA binary``; its fields are found by name (``x y z``
required; ``intensity`` / ``i`` and ``ring`` / ``laser_id`` optional, zero when absent). A .bin is
never guessed as x4 (KITTI): a size that is not a multiple of 5 floats is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import PointCloudError

FIELDS = ("x", "y", "z", "intensity", "ring")
# No LiDAR of the dataset (Pandar40, 200 m) returns a point this far: beyond it a value is garbage, not a return.
MAX_RANGE_M = 1000.0


def validate_points(points: np.ndarray, path: Path | str) -> np.ndarray:
    """Raise on an empty cloud, NaN / inf values or coordinates beyond ``MAX_RANGE_M``; return the (N, 5) array."""
    if points.shape[0] == 0:
        raise PointCloudError(path, "empty point cloud (0 points)")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise PointCloudError(path, f"{int(bad.sum())} points hold NaN or inf (first at index {first})")
    far = (np.abs(points[:, :3]) > MAX_RANGE_M).any(axis=1)
    if far.any():
        first = int(np.flatnonzero(far)[0])
        raise PointCloudError(
            path,
            f"{int(far.sum())} points have a coordinate beyond {MAX_RANGE_M:g} m (first at index "
            f"{first}: {points[first, :3].tolist()}): not LiDAR returns",
        )
    return points


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise PointCloudError(path, f"unreadable point cloud ({exc})") from None


def read_bin(path: Path | str) -> np.ndarray:
    """(N, 5) float32 from a raw float32 x5 file."""
    path = Path(path)
    raw = _read_bytes(path)
    if len(raw) % 4:
        raise PointCloudError(path, f"truncated: {len(raw)} bytes is not a whole number of float32 values")
    n_floats = len(raw) // 4
    if n_floats % 5:
        raise PointCloudError(path, f"{n_floats} float32 values is not a multiple of 5 (x, y, z, intensity, ring)")
    points = np.frombuffer(raw, dtype="<f4").reshape(-1, 5).copy()
    return validate_points(points, path)


def write_bin(path: Path | str, points: np.ndarray) -> None:
    np.ascontiguousarray(points, dtype="<f4").reshape(-1, 5).tofile(path)


def _parse_header(lines: list[bytes], path: Path) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    for i, line in enumerate(lines):
        text = line.decode("ascii", errors="replace").strip()
        if not text or text.startswith("#"):
            continue
        key, *vals = text.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            return header, i + 1
    raise PointCloudError(path, "PCD header has no DATA line")


def read_pcd(path: Path | str) -> np.ndarray:
    """(N, 5) float32 (x, y, z, intensity, ring) from an ASCII or binary PCD."""
    path = Path(path)
    blob = _read_bytes(path)
    lines = blob.split(b"\n")
    header, data_line = _parse_header(lines, path)
    fields = [f.lower() for f in header.get("FIELDS", [])]
    if not {"x", "y", "z"} <= set(fields):
        raise PointCloudError(path, f"PCD FIELDS {fields} lack x, y, z")
    try:
        n_points = int(header.get("POINTS", header.get("WIDTH", ["0"]))[0])
    except ValueError:
        raise PointCloudError(path, f"PCD POINTS is not an integer: {header.get('POINTS')}") from None
    mode = header["DATA"][0].lower() if header["DATA"] else ""
    if mode == "ascii":
        body = b"\n".join(lines[data_line:])
        try:
            table = np.array(body.split(), dtype=np.float64)
        except ValueError:
            raise PointCloudError(path, "PCD ascii body holds a value that is not a number") from None
        if table.size != n_points * len(fields):
            raise PointCloudError(
                path, f"truncated: PCD body has {table.size} values, header promises {n_points} x {len(fields)}"
            )
        table = table.reshape(n_points, len(fields))
    elif mode == "binary":
        sizes = [int(s) for s in header.get("SIZE", ["4"] * len(fields))]
        types = header.get("TYPE", ["F"] * len(fields))
        dtype = np.dtype([(f, {"F": "<f", "I": "<i", "U": "<u"}[t] + str(s)) for f, s, t in zip(fields, sizes, types)])
        offset = len(b"\n".join(lines[:data_line])) + 1
        need = n_points * dtype.itemsize
        if len(blob) - offset < need:
            raise PointCloudError(
                path, f"truncated: PCD binary body has {len(blob) - offset} bytes, header promises {need}"
            )
        rec = np.frombuffer(blob, dtype=dtype, count=n_points, offset=offset)
        table = np.stack([rec[f].astype(np.float64) for f in fields], axis=1)
    else:
        raise PointCloudError(path, f"PCD DATA {mode!r} is not supported (ascii or binary)")
    out = np.zeros((n_points, 5), dtype=np.float32)
    aliases = {"x": ("x",), "y": ("y",), "z": ("z",), "intensity": ("intensity", "i"), "ring": ("ring", "laser_id")}
    for col, name in enumerate(FIELDS):
        for alias in aliases[name]:
            if alias in fields:
                out[:, col] = table[:, fields.index(alias)]
                break
    return validate_points(out, path)


def write_pcd(path: Path | str, points: np.ndarray) -> None:
    """ASCII PCD v0.7 with fields x y z intensity ring."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 5)
    n = len(points)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity ring\n"
        "SIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    with open(path, "w", encoding="ascii") as fh:
        fh.write(header)
        np.savetxt(fh, points, fmt=["%.4f", "%.4f", "%.4f", "%.1f", "%d"])
