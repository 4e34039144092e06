"""One ORAD-3D frame: its files, calibration, points in both frames, projection into the image.

Tolerance (inferred facts of the format notes):
- a frame without ``calib/<ts>.txt`` uses the calibration file nearest in time in its sequence
  (the files of a sequence are identical in every known example);
- points come from ``lidar_data/<ts>.bin`` (raw frame) when present, else from
  ``lidar_data_car_cord_bin/<ts>.bin`` or ``lidar_data_car_cord/<ts>.pcd`` (vehicle frame, rotated
  back with ``lidar_R`` for ``points_raw``);
- a .bin scan with fewer than ``MIN_SCAN_FRACTION`` of the median point count of its sequence's scans (from the file
  sizes) is an error: a file cut on a 20-byte record boundary reads as a smaller cloud, and no scan of a spinning LiDAR
  loses half its returns from one frame to the next;
- an RGBA image loses its alpha channel; any other channel count or bit depth is an error, as is
  an image whose size differs from the sequence's first image or does not hold cam_K's principal
  point;
- ``scene_data/<ts>.*`` may be text of any extension; a ``.json`` file yields its first string
  value under ``text`` / ``answer`` / ``response`` / ``caption``, else the JSON as text.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .calib import Calibration, read_calibration
from .errors import AnnotationError, ImageError
from .pointcloud import read_bin, read_pcd

if TYPE_CHECKING:
    from .dataset import Sequence

_TEXT_KEYS = ("text", "answer", "response", "caption")
MIN_SCAN_FRACTION = 0.5


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnnotationError(path, f"unreadable JSON ({exc})") from None


def project_points(xyz_vehicle: np.ndarray, calib: Calibration, size_wh: tuple[int, int], min_depth: float = 0.1):
    """(N, 3) vehicle frame -> uv (N, 2), depth (N,), valid (N,): z > min_depth and inside the image."""
    xyz = np.asarray(xyz_vehicle, dtype=np.float64).reshape(-1, 3)
    cam = xyz @ calib.cam_RT[:3, :3].T + calib.cam_RT[:3, 3]  # (N, 3) camera frame
    depth = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pix = cam @ calib.cam_K.T
        uv = pix[:, :2] / pix[:, 2:3]
    w, h = size_wh
    valid = (depth > min_depth) & np.isfinite(uv).all(axis=1)
    valid &= (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    return uv, depth, valid


class Frame:
    def __init__(self, sequence: "Sequence", timestamp: int):
        self.sequence = sequence
        self.timestamp = int(timestamp)

    def __repr__(self) -> str:
        return f"Frame({self.sequence.name}, {self.timestamp})"

    @cached_property
    def paths(self) -> dict[str, Path]:
        return self.sequence.frame_paths(self.timestamp)

    @cached_property
    def calib(self) -> Calibration:
        return read_calibration(self.sequence.calib_path(self.timestamp))

    # --- camera -------------------------------------------------------------------------------
    def image_size(self) -> tuple[int, int]:
        """(W, H) read from the image header (no decoding)."""
        from PIL import Image

        path = self._need("image")
        try:
            with Image.open(path) as im:
                return im.size
        except OSError as exc:
            raise ImageError(path, f"unreadable image ({exc})") from None

    def check_image_size(self) -> tuple[int, int]:
        """(W, H) from the image header, an :class:`ImageError` when it differs from the sequence's (no decoding)."""
        w, h = self.image_size()
        expected = self.sequence.image_size()
        if (w, h) != expected:
            raise ImageError(
                self.paths["image"], f"image is {w}x{h}, the sequence's images are {expected[0]}x{expected[1]}"
            )
        return w, h

    def image(self) -> np.ndarray:
        from PIL import Image

        path = self._need("image")
        try:
            with Image.open(path) as im:
                if im.mode == "RGBA":
                    im = im.convert("RGB")
                if im.mode != "RGB":
                    raise ImageError(path, f"image mode {im.mode!r}, expected 8-bit RGB")
                arr = np.asarray(im, dtype=np.uint8)
        except OSError as exc:
            raise ImageError(path, f"unreadable image ({exc})") from None
        h, w = self._check_size(path, arr, "image")
        cx, cy = self.calib.cam_K[0, 2], self.calib.cam_K[1, 2]
        if not (0 < cx < w and 0 < cy < h):
            raise ImageError(path, f"image is {w}x{h} but cam_K's principal point ({cx:.1f}, {cy:.1f}) lies outside it")
        return arr

    def freespace(self) -> np.ndarray | None:
        """``(H, W)`` bool road mask of ``gt_image/<ts>_fillcolor.png``, None when the frame has none."""
        from PIL import Image

        from .freespace import road_mask

        path = self.paths.get("gt_image")
        if path is None:
            return None
        try:
            with Image.open(path) as im:
                rgb = np.asarray(im.convert("RGB"), dtype=np.uint8)
        except OSError as exc:
            raise ImageError(path, f"unreadable free-space mask ({exc})") from None
        self._check_size(path, rgb, "free-space mask")
        return road_mask(rgb)

    def _check_size(self, path: Path, array: np.ndarray, what: str) -> tuple[int, int]:
        """(H, W) of ``array``; an :class:`ImageError` when it differs from the sequence's image size."""
        h, w = array.shape[:2]
        expected = self.sequence.image_size()
        if (w, h) != expected:
            raise ImageError(path, f"{what} is {w}x{h}, the sequence's images are {expected[0]}x{expected[1]}")
        return h, w

    def project(self, xyz_vehicle: np.ndarray):
        """(N, 3) vehicle frame -> uv (N, 2) pixels, depth (N,) camera z, valid (N,) bool."""
        return project_points(xyz_vehicle, self.calib, self.sequence.image_size())

    # --- lidar --------------------------------------------------------------------------------
    def points_raw(self) -> np.ndarray:
        """(N, 5) float32 x, y, z, intensity, ring in the raw LiDAR frame (X left, Y back, Z up)."""
        if "lidar" in self.paths:
            return self._read_scan("lidar")
        pts = self._vehicle_file_points()
        pts[:, :3] = self.calib.vehicle_to_lidar(pts[:, :3].astype(np.float64))
        return pts

    def points(self) -> np.ndarray:
        """(N, 5) float32 with xyz in the vehicle frame (X right, Y forward, Z up)."""
        if "lidar" not in self.paths:
            return self._vehicle_file_points()
        pts = self.points_raw()
        pts[:, :3] = self.calib.lidar_to_vehicle(pts[:, :3].astype(np.float64))
        return pts

    def _vehicle_file_points(self) -> np.ndarray:
        if "lidar_car_bin" in self.paths:
            return self._read_scan("lidar_car_bin")
        if "lidar_car_pcd" in self.paths:
            return read_pcd(self.paths["lidar_car_pcd"])
        self._need("lidar")
        return self._read_scan("lidar")

    def _read_scan(self, kind: str) -> np.ndarray:
        """A .bin scan, checked against its sequence's typical point count (``MIN_SCAN_FRACTION``)."""
        from .errors import PointCloudError

        path = self.paths[kind]
        points = read_bin(path)
        median = self.sequence.median_scan_points(kind)
        if len(points) < MIN_SCAN_FRACTION * median:
            raise PointCloudError(
                path,
                f"truncated: {len(points)} points, under {MIN_SCAN_FRACTION:.0%} of the median "
                f"{median:.0f} of the sequence's scans (a file cut on a 20-byte record boundary?)",
            )
        return points

    # --- annotations --------------------------------------------------------------------------
    def local_path(self) -> dict | None:
        path = self.paths.get("local_path")
        return None if path is None else read_json(path)

    def labels(self) -> dict | None:
        path = self.paths.get("labels")
        if path is None:
            return None
        data = read_json(path)
        if not isinstance(data, dict):
            raise AnnotationError(path, f"labels must be a JSON object, got {type(data).__name__}")
        return data

    def scene_text(self) -> str | None:
        path = self.paths.get("scene")
        if path is None:
            return None
        if path.suffix.lower() == ".json":
            data = read_json(path)
            if isinstance(data, dict):
                for key in _TEXT_KEYS:
                    if isinstance(data.get(key), str):
                        return data[key]
            return data if isinstance(data, str) else json.dumps(data)
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise AnnotationError(path, f"unreadable scene text ({exc})") from None

    def _need(self, kind: str) -> Path:
        if kind not in self.paths:
            from .errors import LayoutError

            raise LayoutError(self.sequence.path, f"frame {self.timestamp} has no {kind} file")
        return self.paths[kind]
