"""One sequence -> its poses, its readable keyframes and their planning targets.

Every frame's LiDAR is read (odometry uses every frame; a frame whose scan does not read is dropped
from the pose sequence and counted). Keyframes are the frames whose index in the sequence is a
multiple of ``keyframe_stride``; each must also have a readable calibration, image (full decode
with ``check_image="decode"``, the default, or only its header's size with ``"header"``) and labels from the annotator, else it is skipped and
counted under a stable reason such as ``"PointCloudError in lidar_data/"``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wild_drive.batch import HORIZONS_S
from wild_drive.build.odometry import kiss_icp_poses, trajectory_error
from wild_drive.build.trajectory import fit_path, planning_targets

POSE_SOURCES = ("kiss_icp", "file", "auto")
IMAGE_CHECKS = ("none", "header", "decode")


@dataclass
class SequenceResult:
    split: str
    name: str
    frames: int = 0
    pose_source: str = ""
    ate: dict | None = None
    samples: list[dict] = field(default_factory=list)  # one per good keyframe (no action yet)
    futures: np.ndarray | None = None  # (M, F, 2) of every posed frame
    future_mask: np.ndarray | None = None  # (M, F)
    waypoints: np.ndarray | None = None  # (M, T, 2)
    waypoint_mask: np.ndarray | None = None  # (M, T)
    skipped: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)
    odometry_s: float = 0.0


def skip_reason(error: Exception) -> str:
    """A stable counting key: the error class and, for reader errors, the folder of the file."""
    path = getattr(error, "path", None)
    if path is not None and getattr(path, "parent", None) is not None and path.suffix:
        return f"{type(error).__name__} in {path.parent.name}/"
    return getattr(error, "reason", None) or type(error).__name__


def _note(result: SequenceResult, error: Exception) -> None:
    result.skipped[skip_reason(error)] += 1
    if len(result.examples) < 5:
        result.examples.append(str(error))


def process_sequence(
    seq: Any,
    *,
    annotator: Any,
    poses: str = "kiss_icp",
    keyframe_stride: int = 1,
    kiss_icp: dict | None = None,
    check_image: str = "decode",
    future_step_s: float = 0.5,
    future_s: float = 10.0,
    progress: Any = None,
) -> SequenceResult:
    import time

    from wild_drive.data.annotators.base import AnnotationFailure
    from wild_drive.data.orad3d import ORAD3DError

    if poses not in POSE_SOURCES:
        raise ValueError(f"poses must be one of {POSE_SOURCES}, got {poses!r}")
    if check_image not in IMAGE_CHECKS:
        raise ValueError(f"check_image must be one of {IMAGE_CHECKS}, got {check_image!r}")
    result = SequenceResult(seq.split, seq.name)
    timestamps = list(seq.timestamps)
    result.frames = len(timestamps)
    file_poses = None  # read whatever the mode: it is the reference of the ATE when KISS-ICP runs
    try:
        file_poses = seq.poses()
    except ORAD3DError as error:
        if poses == "file":
            raise
        _note(result, error)
    source = "file" if poses == "file" or (poses == "auto" and file_poses is not None) else "kiss_icp"
    if source == "file" and file_poses is None:
        raise FileNotFoundError(f"poses=file but {seq.path / 'poses.txt'} does not exist")
    result.pose_source = source

    good: list[int] = []  # indices into timestamps with a readable scan
    scans: list[np.ndarray] = []
    for index, ts in enumerate(timestamps):
        if source == "file" and index % keyframe_stride:
            good.append(index)  # file poses: only keyframes' scans need to be read
            if progress is not None:
                progress(1)
            continue
        try:
            points = seq.frame(ts).points()
        except ORAD3DError as error:
            _note(result, error)
        else:
            good.append(index)
            if source == "kiss_icp":
                scans.append(points)
        if progress is not None:
            progress(1)
    if not good:
        return result

    times_ms = np.asarray([timestamps[i] for i in good], dtype=np.int64)
    path = None
    if source == "kiss_icp":
        start = time.perf_counter()
        pose_array = kiss_icp_poses(scans, kiss_icp)
        result.odometry_s = time.perf_counter() - start
        t0 = int(times_ms[0])
        if file_poses is not None:
            reference = np.stack([file_poses[int(t)] for t in times_ms])
            reference = np.linalg.inv(reference[0]) @ reference  # same origin as KISS-ICP: the first posed frame
            result.ate = trajectory_error(reference, pose_array)
    else:
        # the path runs through every row of poses.txt (it may be denser than the frames and run past them)
        from wild_drive.data.orad3d import read_poses

        rows = np.asarray(sorted(read_poses(seq.path / "poses.txt")), dtype=np.int64)
        t0 = int(min(rows[0], times_ms[0]))
        pose_array = np.stack([file_poses[int(t)] for t in times_ms])
        path = fit_path((rows - t0) / 1000.0, np.stack([file_poses[int(t)][:3, 3] for t in rows]))
    del scans
    targets = planning_targets(pose_array, (times_ms - t0) / 1000.0, HORIZONS_S, future_step_s, future_s, path)
    result.futures, result.future_mask = targets["future"], targets["future_mask"]
    result.waypoints, result.waypoint_mask = targets["waypoints"], targets["waypoint_mask"]

    for row, index in enumerate(good):
        if index % keyframe_stride:
            continue
        frame = seq.frame(timestamps[index])
        try:
            calib = frame.calib
            if check_image == "header":
                frame.check_image_size()
            elif check_image == "decode":
                frame.image()
            labels = annotator(frame)
        except (ORAD3DError, AnnotationFailure) as error:
            _note(result, error)
            continue
        result.samples.append(
            {
                "row": row,
                "frame_index": index,
                "timestamp": int(timestamps[index]),
                "time_s": float((timestamps[index] - t0) / 1000.0),
                "frame": frame,
                "calib": calib,
                "labels": labels,
                "pose": pose_array[row],
                "waypoints": targets["waypoints"][row],
                "waypoint_mask": targets["waypoint_mask"][row],
                "velocity": targets["velocity"][row],
                "future": targets["future"][row],
                "future_mask": targets["future_mask"][row],
            }
        )
    return result
