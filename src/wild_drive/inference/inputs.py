"""What ``predict`` reads: OR-C2P samples of a split, or raw ORAD-3D frames (one frame, or a sequence folder).

Every input becomes the sample dict of :class:`~wild_drive.data.dataset.ORC2PDataset`, so ``collate`` batches it.
A raw frame carries no ground truth (``known`` False: empty caption and labels, no valid waypoint); a sensor it lacks
is absent (``camera_present`` / ``lidar_present`` False, as when the router's training drops it), e.g. the real ORFD
frames, which have camera and calibration but no LiDAR. ``obstacle_roles`` comes from ``labels/<ts>.json`` where the
frame has one (the synthetic worlds do), for the figure.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from wild_drive.batch import HORIZONS_S

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass
class Inputs:
    kind: str  # "orc2p" | "sequence" | "frame"
    name: str  # the split, or the sequence folder's name
    samples: list[dict]  # ORC2PDataset sample dicts, in time order within each sequence
    known: bool  # ground truth (caption, labels, waypoints) known


def read_inputs(
    source: str,
    *,
    manifest_dir: str | Path,
    limit: int | None = None,
    image_size: tuple[int, int] | None = None,
    root: str | Path | None = None,
    sequence: str | None = None,
    timestamp: int | None = None,
) -> Inputs:
    """``source``: a split name of the OR-C2P manifests in ``manifest_dir`` (``testing``; ``sequence`` and
    ``timestamp`` pick among its samples), an ORAD-3D sequence folder, or one frame's image / ``.bin`` file inside
    one. ``limit``: the first N frames."""
    from wild_drive.data.orad3d.dataset import SPLITS

    if source in SPLITS:
        from wild_drive.data.dataset import ORC2PDataset

        manifest = Path(manifest_dir) / f"{source}.jsonl"
        dataset = ORC2PDataset(manifest, image_size=image_size, root=root, obstacle_location=True)
        chosen = [
            i
            for i, r in enumerate(dataset.records)
            if (sequence is None or r["sequence"] == str(sequence))
            and (timestamp is None or int(r["timestamp"]) == int(timestamp))
        ]
        if not chosen:
            raise ValueError(f"{manifest}: no sample of sequence={sequence} timestamp={timestamp}")
        chosen = chosen[: None if limit is None else int(limit)]
        return Inputs("orc2p", source, [dataset[i] for i in chosen], True)
    path = Path(source)
    if path.is_dir():
        from wild_drive.data.orad3d import Sequence

        sequence = Sequence(path, path.parent.name)
        stamps = sequence.timestamps[: None if limit is None else int(limit)]
        return Inputs("sequence", sequence.name, [raw_sample(sequence.frame(t), image_size) for t in stamps], False)
    if path.is_file():
        from wild_drive.data.orad3d import Sequence

        if not path.stem.isdigit():
            raise ValueError(f"predict input {path}: a frame's file is named by its millisecond timestamp")
        sequence = Sequence(path.parent.parent, path.parent.parent.parent.name)
        return Inputs("frame", sequence.name, [raw_sample(sequence.frame(int(path.stem)), image_size)], False)
    raise FileNotFoundError(
        f"predict input {source!r}: not a split ({', '.join(SPLITS)}) of {manifest_dir}, "
        "an ORAD-3D sequence folder or a frame's file"
    )


def raw_sample(frame, image_size: tuple[int, int] | None) -> dict:
    """One raw ORAD-3D frame as a sample dict; the sensors it lacks are absent."""
    from wild_drive.data.dataset import resize_image

    calib = frame.calib
    has_camera = "image" in frame.paths
    has_lidar = any(kind in frame.paths for kind in ("lidar", "lidar_car_bin", "lidar_car_pcd"))
    if not (has_camera or has_lidar):
        raise ValueError(f"{frame}: neither an image nor a LiDAR sweep")
    if has_camera:
        image = torch.from_numpy(np.array(frame.image(), copy=True)).permute(2, 0, 1).float() / 255.0  # (3, H, W)
    else:  # the camera's frame size from its principal point: a blank image the camera encoder reads as absent
        width, height = (int(round(2 * calib.cam_K[0, 2])), int(round(2 * calib.cam_K[1, 2])))
        image = torch.zeros(3, height, width)
    image, cam_K = resize_image(image, calib.cam_K, image_size)
    points = frame.points() if has_lidar else np.zeros((0, 5), dtype=np.float32)
    roles = None
    if frame.paths.get("labels") is not None:
        from wild_drive.data.obstacle_location import obstacle_roles

        found = obstacle_roles(frame.labels(), frame.paths["labels"])
        roles = None if found is None else torch.tensor(found)
    steps = len(HORIZONS_S)
    return {
        "image": image,
        "freespace": None,
        "obstacle_xy": None,
        "obstacle_roles": roles,
        "points": torch.tensor(points, dtype=torch.float32),
        "cam_K": torch.as_tensor(cam_K, dtype=torch.float32),
        "cam_RT": torch.as_tensor(calib.cam_RT, dtype=torch.float32),
        "waypoints": torch.zeros(steps, 2),
        "waypoint_mask": torch.zeros(steps, dtype=torch.bool),
        "velocity": torch.zeros(2),
        "action": 0,
        "caption": "",
        "labels": {},
        "weather": "",
        "illumination": "",
        "sequence": frame.sequence.name,
        "timestamp": frame.timestamp,
        "camera_present": has_camera,
        "lidar_present": has_lidar,
    }


def batches(samples: list[dict], size: int) -> Iterator[list[dict]]:
    for start in range(0, len(samples), size):
        yield samples[start : start + size]
