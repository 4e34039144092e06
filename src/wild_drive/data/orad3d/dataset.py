"""The ORAD-3D root (``training/ validation/ testing/``) and its sequences.

Tolerance (inferred facts of the format notes): a sequence's timestamps are the union of the
stems of ``image_data/`` and ``lidar_data/`` (falling back to the vehicle-frame LiDAR folders when
neither exists); images may be ``.png`` or ``.jpg``; a frame whose stamp is not a row of
``poses.txt`` takes the nearest row within ``POSE_TOLERANCE_MS`` (camera and LiDAR stamps of a
frame may differ by a few ms), and only a frame with no row that close is an error.
"""

from __future__ import annotations

from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from .errors import ImageError, LayoutError, PoseError, TimestampError
from .frame import Frame
from .poses import read_poses

SPLITS = ("training", "validation", "testing")
POSE_TOLERANCE_MS = 20

# kind -> (folder, allowed suffixes); the frame's files are looked up by timestamp stem.
FILE_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "image": ("image_data", (".png", ".jpg", ".jpeg")),
    "lidar": ("lidar_data", (".bin",)),
    "lidar_car_pcd": ("lidar_data_car_cord", (".pcd",)),
    "lidar_car_bin": ("lidar_data_car_cord_bin", (".bin",)),
    "calib": ("calib", (".txt",)),
    "local_path": ("local_path", (".json",)),
    "scene": ("scene_data", ()),  # any suffix
    "labels": ("labels", (".json",)),
    "dense_depth": ("dense_depth", (".png",)),
    "sparse_depth": ("sparse_depth", (".png",)),
    "gt_image": ("gt_image", ("_fillcolor.png",)),  # the stamp is the name before the suffix
}
_STAMP_KINDS = ("image", "lidar")
_FALLBACK_STAMP_KINDS = ("lidar_car_bin", "lidar_car_pcd")


class Sequence:
    def __init__(self, path: Path, split: str):
        self.path = Path(path)
        self.split = split
        self.name = self.path.name

    def __repr__(self) -> str:
        return f"Sequence({self.split}/{self.name})"

    @lru_cache(maxsize=None)
    def _index(self, kind: str) -> dict[int, Path]:
        folder, suffixes = FILE_KINDS[kind]
        directory = self.path / folder
        if not directory.is_dir():
            return {}
        index: dict[int, Path] = {}
        for file in directory.iterdir():
            if file.name.startswith(".") or not file.is_file():
                continue
            suffix = next((x for x in suffixes if file.name.lower().endswith(x)), None)
            if suffixes and suffix is None:
                continue
            stem = file.name[: -len(suffix)] if suffix and not suffix.startswith(".") else file.name.split(".")[0]
            if not stem.isdigit():
                raise LayoutError(file, "file name is not a millisecond timestamp")
            ts = int(stem)
            if ts in index:
                raise TimestampError(file, f"duplicate timestamp {ts} (also {index[ts].name})")
            index[ts] = file
        return index

    @cached_property
    def timestamps(self) -> list[int]:
        stamps: set[int] = set()
        for kind in _STAMP_KINDS:
            stamps |= set(self._index(kind))
        if not stamps:
            for kind in _FALLBACK_STAMP_KINDS:
                stamps |= set(self._index(kind))
        if not stamps:
            raise LayoutError(self.path, "sequence has no frames (no image_data/ or lidar_data/ files)")
        return sorted(stamps)

    def frame_paths(self, ts: int) -> dict[str, Path]:
        paths = {kind: self._index(kind)[ts] for kind in FILE_KINDS if ts in self._index(kind)}
        if "calib" not in paths and self._index("calib"):
            paths["calib"] = self.calib_path(ts)
        return paths

    def calib_path(self, ts: int) -> Path:
        index = self._index("calib")
        if not index:
            raise LayoutError(self.path / "calib", "no calibration files")
        if ts in index:
            return index[ts]
        keys = np.fromiter(index, dtype=np.int64)
        return index[int(keys[np.argmin(np.abs(keys - ts))])]

    @lru_cache(maxsize=None)
    def median_scan_points(self, kind: str) -> float:
        """The median point count of the sequence's ``kind`` .bin scans, from their file sizes (20 bytes a point)."""
        sizes = [p.stat().st_size // 20 for p in self._index(kind).values()]
        return float(np.median(sizes)) if sizes else 0.0

    def frame(self, ts: int) -> Frame:
        if ts not in set(self.timestamps):
            raise LayoutError(self.path, f"no frame with timestamp {ts}")
        return Frame(self, ts)

    def image_size(self) -> tuple[int, int]:
        """(W, H) of the sequence's first image: the size every image of the sequence must have."""
        return self._image_size

    @cached_property
    def _image_size(self) -> tuple[int, int]:
        from PIL import Image

        index = self._index("image")
        if not index:
            raise LayoutError(self.path / "image_data", "no images")
        first = index[min(index)]
        try:
            with Image.open(first) as im:
                return im.size
        except OSError as exc:
            raise ImageError(first, f"unreadable image ({exc})") from None

    def poses(self) -> dict[int, np.ndarray] | None:
        return self._poses

    @cached_property
    def _poses(self) -> dict[int, np.ndarray] | None:
        path = self.path / "poses.txt"
        if not path.is_file():
            return None
        poses = read_poses(path)
        keys = np.fromiter(poses, dtype=np.int64)
        missing = []
        for ts in self.timestamps:
            if ts in poses:
                continue
            nearest = int(keys[np.argmin(np.abs(keys - ts))])
            if abs(nearest - ts) <= POSE_TOLERANCE_MS:
                poses[ts] = poses[nearest]
            else:
                missing.append(ts)
        if missing:
            raise PoseError(
                path,
                f"no pose for {len(missing)} frame(s), first {missing[0]} "
                f"(nearest row more than {POSE_TOLERANCE_MS} ms away)",
            )
        return dict(sorted(poses.items()))


class ORAD3D:
    def __init__(self, root: Path | str):
        self.root = Path(root)
        if not self.root.is_dir():
            raise LayoutError(self.root, "ORAD-3D root is not a directory")
        self.splits = [s for s in SPLITS if (self.root / s).is_dir()]
        if not self.splits:
            raise LayoutError(self.root, f"no split folder ({', '.join(SPLITS)})")

    def __repr__(self) -> str:
        return f"ORAD3D({self.root})"

    def sequences(self, split: str) -> list[Sequence]:
        if split not in self.splits:
            raise LayoutError(self.root / split, f"split not present (present: {self.splits})")
        folder = self.root / split
        return [Sequence(p, split) for p in sorted(folder.iterdir()) if p.is_dir() and not p.name.startswith(".")]
