"""Reader of the ORAD-3D on-disk layout (and of the synthetic worlds of ``wild_drive.synth``).

    ds = ORAD3D(root)                      # root holding training/ validation/ testing/
    seq = ds.sequences("training")[0]
    frame = seq.frame(seq.timestamps[0])
    frame.points()                         # (N, 5) vehicle frame: X right, Y forward, Z up
    uv, depth, valid = frame.project(frame.points()[:, :3])

Every error is an ``ORAD3DError`` subclass whose message names the file and the fault. Where the
dataset's format is only inferred, the reader is tolerant: see the docstrings of ``calib``,
``pointcloud``, ``poses``, ``frame`` and ``dataset``.
"""

from .calib import Calibration, read_calibration, write_calibration
from .dataset import ORAD3D, SPLITS, Sequence
from .errors import (
    AnnotationError,
    CalibrationError,
    ImageError,
    LayoutError,
    ORAD3DError,
    PointCloudError,
    PoseError,
    TimestampError,
)
from .frame import Frame, project_points
from .pointcloud import read_bin, read_pcd, write_bin, write_pcd
from .poses import matrix_to_xyz_rpy, pose_matrix, read_poses, write_poses

__all__ = [
    "ORAD3D",
    "Sequence",
    "Frame",
    "Calibration",
    "ORAD3DError",
    "SPLITS",
    "AnnotationError",
    "CalibrationError",
    "ImageError",
    "LayoutError",
    "PointCloudError",
    "PoseError",
    "TimestampError",
    "project_points",
    "read_calibration",
    "write_calibration",
    "read_bin",
    "write_bin",
    "read_pcd",
    "write_pcd",
    "read_poses",
    "write_poses",
    "pose_matrix",
    "matrix_to_xyz_rpy",
]
