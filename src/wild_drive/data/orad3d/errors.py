"""Errors of the ORAD-3D reader: each names the offending file and the fault."""

from __future__ import annotations

from pathlib import Path


class ORAD3DError(Exception):
    """Base class: ``ORAD3DError(path, fault)`` reads ``"<path>: <fault>"``."""

    def __init__(self, path: Path | str, fault: str):
        self.path = Path(path)
        self.fault = fault
        super().__init__(f"{self.path}: {fault}")


class LayoutError(ORAD3DError):
    """A folder or file the layout requires is missing, or a file name is not a timestamp."""


class PointCloudError(ORAD3DError):
    """A point cloud is truncated, not float32 x5, holds NaN/inf, or is empty."""


class CalibrationError(ORAD3DError):
    """A calibration key is missing or malformed, or a matrix is not what its key promises."""


class ImageError(ORAD3DError):
    """An image is unreadable or of an unexpected size / channel count."""


class TimestampError(ORAD3DError):
    """Timestamps are duplicated or not strictly increasing."""


class PoseError(ORAD3DError):
    """``poses.txt`` is malformed or has no pose for a frame."""


class AnnotationError(ORAD3DError):
    """A JSON / text annotation (local_path, labels, scene_data) is unreadable."""
