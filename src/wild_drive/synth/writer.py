"""Write a synthetic sequence in the ORAD-3D layout (plus ``labels/``).

Per frame: ``image_data/<ts>.png``, ``lidar_data/<ts>.bin`` (raw LiDAR frame), ``calib/<ts>.txt``,
``local_path/<ts>.json``, ``scene_data/<ts>.txt``, ``labels/<ts>.json``; optionally
``lidar_data_car_cord/<ts>.pcd``, ``lidar_data_car_cord_bin/<ts>.bin``, ``dense_depth/<ts>.png`` and
``gt_image/<ts>_fillcolor.png`` (the free-space ground truth, on by default).
Per sequence: ``poses.txt`` at 10 Hz for every tick, which runs ``pose_tail_s`` past the last
frame so that every frame has its future (frames may be every ``frame_stride``-th tick).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from wild_drive.data.orad3d.calib import write_calibration
from wild_drive.data.orad3d.freespace import fillcolor
from wild_drive.data.orad3d.pointcloud import write_bin, write_pcd
from wild_drive.data.orad3d.poses import write_poses

from .scene_text import compose
from .world import Sequence, SequenceSpec, build_sequence, render_frame

PATH_SPACING_M = 2.0
PATH_POINTS = 30


def relative_poses(poses: np.ndarray) -> np.ndarray:
    """(T, 4, 4) world <- vehicle -> (T, 4, 4) first-scan vehicle <- vehicle."""
    return np.linalg.inv(poses[0])[None] @ poses


def _path(positions: np.ndarray, pose: np.ndarray) -> list[list[float]]:
    """Points every ~2 m of travel along ``positions`` (M, 3), in the vehicle frame of ``pose``."""
    if len(positions) < 2:
        return []
    step = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    dist = np.concatenate([[0], np.cumsum(step)])
    marks = np.arange(PATH_SPACING_M, min(dist[-1], PATH_SPACING_M * PATH_POINTS) + 1e-9, PATH_SPACING_M)
    if len(marks) == 0:
        return []
    pts = np.stack([np.interp(marks, dist, positions[:, i]) for i in range(3)], 1)
    local = (pts - pose[:3, 3]) @ pose[:3, :3]
    return np.round(local, 3).tolist()


def local_path(seq: Sequence, tick: int, rng: np.random.Generator) -> dict:
    positions = seq.ego.pose[:, :3, 3]
    pose = seq.ego.pose[tick]
    future = _path(positions[tick:], pose)
    past = _path(positions[: tick + 1][::-1], pose)
    shift = float(rng.uniform(-1.5, 1.5))
    hmi = lambda path: [[p[0] + shift, p[1], p[2]] for p in path]  # noqa: E731
    return {
        "trajectory_ins": future,
        "trajectory_ins_past": past,
        "trajectory_hmi": hmi(future),
        "trajectory_hmi_past": hmi(past),
        "timestamp": int(seq.stamps[tick]),
        "curvature": 0.0,
        "utm_pose": [0.0, 0.0, 0.0],
    }


def _png(path: Path, array: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(array).save(path, compress_level=1)


def write_sequence(spec: SequenceSpec, cfg, root: Path, progress: Callable[[int], None] | None = None) -> dict:
    seq = build_sequence(spec, cfg)
    out = Path(root) / spec.split / spec.name
    folders = ["image_data", "lidar_data", "calib", "local_path", "scene_data", "labels"]
    folders += ["lidar_data_car_cord"] * bool(cfg.write_pcd) + ["lidar_data_car_cord_bin"] * bool(cfg.write_car_bin)
    folders += ["dense_depth"] * bool(cfg.write_dense_depth) + ["gt_image"] * bool(cfg.write_gt_image)
    for f in folders:
        (out / f).mkdir(parents=True, exist_ok=True)
    rel = relative_poses(seq.ego.pose)
    write_poses(out / "poses.txt", {int(ts): rel[k] for k, ts in enumerate(seq.stamps)})
    text_rng = np.random.default_rng([spec.seed, 7])
    n_points = []
    for tick in seq.frame_ticks:
        frame = render_frame(seq, int(tick), cfg)
        ts = frame.timestamp
        _png(out / "image_data" / f"{ts}.png", frame.camera.image)
        write_bin(out / "lidar_data" / f"{ts}.bin", frame.lidar.points_raw)
        write_calibration(out / "calib" / f"{ts}.txt", seq.calib)
        (out / "local_path" / f"{ts}.json").write_text(json.dumps(local_path(seq, int(tick), text_rng)))
        (out / "scene_data" / f"{ts}.txt").write_text(compose(frame.labels, text_rng) + "\n", encoding="utf-8")
        (out / "labels" / f"{ts}.json").write_text(json.dumps(frame.labels, indent=1))
        if cfg.write_pcd or cfg.write_car_bin:
            car = frame.lidar.points_raw.copy()
            car[:, :3] = frame.lidar.points_raw[:, :3] @ seq.calib.lidar_R.T + seq.calib.lidar_T
            if cfg.write_pcd:
                write_pcd(out / "lidar_data_car_cord" / f"{ts}.pcd", car)
            if cfg.write_car_bin:
                write_bin(out / "lidar_data_car_cord_bin" / f"{ts}.bin", car)
        if cfg.write_dense_depth:
            depth = np.clip(frame.camera.depth * 256, 0, 65535).astype(np.uint16)
            from PIL import Image

            Image.fromarray(depth).save(out / "dense_depth" / f"{ts}.png")
        if cfg.write_gt_image:
            _png(out / "gt_image" / f"{ts}_fillcolor.png", fillcolor(frame.camera.surface))
        n_points.append(len(frame.lidar.points_raw))
        if progress is not None:
            progress(1)
    return {
        "sequence": f"{spec.split}/{spec.name}",
        "frames": len(seq.frame_ticks),
        "mean_points": float(np.mean(n_points)),
    }
