"""``ORC2PDataset``: the samples of one OR-C2P manifest (``<out_dir>/<split>.jsonl``) as tensors.

Each record names its frame (``split``, ``sequence``, ``timestamp``); the camera image, the LiDAR
points and the calibration are read through the ORAD-3D reader (``wild_drive.data.orad3d``), so
real and synthetic roots share one path. The root is the ``root`` argument, else the ``root`` of
the ``metadata.json`` beside the manifest (record paths are relative to it). The records stay in the file
(:class:`~wild_drive.data.manifest_records.ManifestRecords`): memory does not grow with the manifest.

With ``cache_frames`` each frame's decoded arrays (:class:`FrameArrays`) stay in memory after its first read; a
sample always gets copies of them.

A sample is a dict: ``image`` (3, H, W) float [0, 1]; ``points`` (N, 5) float x, y, z, intensity,
ring in the vehicle frame (the ring stays for the beam corruptions; ``collate`` drops it);
``cam_K`` (3, 3) scaled to the returned image size; ``cam_RT`` (4, 4) vehicle -> camera;
``waypoints`` (T, 2), ``waypoint_mask`` (T,), ``velocity`` (2,), ``action`` (long index into
ACTIONS); ``caption``, ``labels``, ``weather``, ``illumination``, ``sequence``, ``timestamp``;
``camera_present`` / ``lidar_present`` bools; ``freespace`` (H, W) float, the road fraction of each pixel
of the returned image (``gt_image/<ts>_fillcolor.png``; read only with ``freespace=True``, else None, and None
for a frame without one); ``obstacle_xy`` (2,) float, the labelled obstacle's x, y in the vehicle frame
(:mod:`wild_drive.data.obstacle_location`; NaN when the labels name no obstacle; read only with
``obstacle_location=True``, else None, and None for a frame without such labels); ``obstacle_roles`` (K, 3) float,
each obstacle ahead as x, y, role code (:func:`wild_drive.data.obstacle_location.obstacle_roles`; read and None
alike); with an encoder token cache attached (``encoder_tokens``, :mod:`wild_drive.data.encoder_tokens`) also
``camera_tokens`` / ``lidar_tokens`` (H, W, D), the frozen encoder's output for the sample as transformed. Transforms
(corruptions, ``ModalityDrop``) run in order as ``t(sample, seed=s)`` with ``s`` derived from (``seed``,
epoch, index): deterministic for a seed, different per epoch after ``set_epoch``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from wild_drive.batch import ACTIONS
from wild_drive.data.manifest_records import ManifestRecords

Transform = Callable[..., dict]


def read_manifest(path: str | Path) -> list[dict]:
    """The records of a manifest, each checked (:mod:`wild_drive.data.manifest_check`): a fault names file:line."""
    from wild_drive.data.manifest_check import check_record

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"OR-C2P manifest {path} does not exist (build it with `python -m wild_drive.build`)")
    records = []
    with path.open(encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}:{lineno}: not a JSON record ({exc})") from None
            records.append(check_record(record, f"{path}:{lineno}"))
    return records


def manifest_root(path: str | Path) -> Path:
    meta = Path(path).parent / "metadata.json"
    if not meta.is_file():
        raise FileNotFoundError(f"{meta} is missing: pass root= to ORC2PDataset or rebuild the benchmark")
    try:
        data = json.loads(meta.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{meta}: unreadable JSON ({exc}): an interrupted build? rebuild the benchmark") from None
    if not isinstance(data, dict) or not isinstance(data.get("root"), str):
        raise ValueError(f"{meta}: field 'root' is missing (not a metadata.json of wild_drive.build)")
    return Path(data["root"])


def check_root(root: Path, records: Iterable[dict], manifest: Path) -> None:
    """Every sequence folder the records name exists under ``root`` (a moved or deleted world is named here, not as
    an empty sequence at the first read); ``records`` may be a :class:`ManifestRecords` (its ``sequences`` are used)."""
    if not root.is_dir():
        raise FileNotFoundError(
            f"{manifest}: its root {root} is not a directory (moved or deleted?): pass root= or rebuild the benchmark"
        )
    named = getattr(records, "sequences", None)
    for split, sequence in sorted(named if named is not None else {(r["split"], r["sequence"]) for r in records}):
        if not (root / split / sequence).is_dir():
            raise FileNotFoundError(
                f"{manifest}: sequence {split}/{sequence} is not under its root {root} (moved or "
                "deleted?): pass root= or rebuild the benchmark"
            )


def augmentations() -> dict[str, type]:
    """The training augmentations by name (label-aware, so not sensor corruptions)."""
    from wild_drive.data.augment.mirror import Mirror
    from wild_drive.data.corruptions.modality_drop import ModalityDrop

    return {"modality_drop": ModalityDrop, "mirror": Mirror}


def build_transforms(specs: Iterable[Any] | None) -> list[Transform]:
    """Transforms from config entries: a callable, an augmentation name ("modality_drop", "mirror"), a
    corruption name, or a mapping ``{name: ..., severity: ...}`` (an augmentation's takes its arguments)."""
    from wild_drive.data.corruptions.base import build_corruption

    table = augmentations()
    out: list[Transform] = []
    for spec in specs or ():
        if callable(spec):
            out.append(spec)
            continue
        params = {"name": spec} if isinstance(spec, str) else dict(spec)
        name = params.pop("name")
        out.append(table[name](**params) if name in table else build_corruption(name, **params))
    return out


def resize_image(
    image: torch.Tensor, cam_K: np.ndarray, size_hw: tuple[int, int] | None
) -> tuple[torch.Tensor, np.ndarray]:
    """(3, H, W) image and its intrinsics -> resized to ``size_hw`` with K scaled alike."""
    if size_hw is None or tuple(image.shape[-2:]) == tuple(size_hw):
        return image, cam_K
    h, w = image.shape[-2:]
    new_h, new_w = size_hw
    image = F.interpolate(image[None], size=(new_h, new_w), mode="bilinear", antialias=True, align_corners=False)[0]
    scale = np.diag([new_w / w, new_h / h, 1.0])
    return image.clamp(0, 1), scale @ cam_K


def resize_mask(mask: torch.Tensor, size_hw: tuple[int, int]) -> torch.Tensor:
    """(H0, W0) bool -> (H, W) float: the fraction of each output pixel that the mask covers."""
    mask = mask.float()
    if tuple(mask.shape) == tuple(size_hw):
        return mask
    return F.interpolate(mask[None, None], size=size_hw, mode="area")[0, 0]


@dataclass(frozen=True)
class FrameArrays:
    """One frame as read from its files: calibration, (H, W, 3) uint8 image, (N, 5) points, (H, W) bool road mask or
    None, the labelled obstacle's (x, y) or None, the obstacles ahead as (K, 3) x, y, role code or None."""

    calib: Any
    image: np.ndarray
    points: np.ndarray
    road: np.ndarray | None
    obstacle_xy: tuple[float, float] | None
    obstacle_roles: np.ndarray | None = None


class ORC2PDataset(torch.utils.data.Dataset):
    def __init__(
        self,
        manifest_path: str | Path,
        *,
        transforms: Iterable[Any] | None = None,
        image_size: tuple[int, int] | None = None,
        root: str | Path | None = None,
        seed: int = 0,
        freespace: bool = False,
        obstacle_location: bool = False,
        cache_frames: bool = False,
    ) -> None:
        self.manifest_path = Path(manifest_path)
        # keep each frame's decoded arrays after its first read (in this process: with num_workers 0 every epoch after
        # the first reads none of the files again)
        self.cache_frames = bool(cache_frames)
        self._frames: dict[int, FrameArrays] = {}
        self.freespace = bool(freespace)  # read the gt_image masks (only a free-space head needs them)
        self.obstacle_location = bool(obstacle_location)  # read labels/<ts>.json (only an obstacle head needs it)
        self.records = ManifestRecords(self.manifest_path)  # read from the file when asked (memory: two int64 a record)
        self.root = Path(root) if root is not None else manifest_root(self.manifest_path)
        check_root(self.root, self.records, self.manifest_path)
        self.transforms = build_transforms(transforms)
        self.image_size = tuple(image_size) if image_size is not None else None
        self.seed = int(seed)
        self.epoch = 0
        self._sequences: dict[tuple[str, str], Any] = {}
        # the frozen encoders' outputs by kind (``camera`` / ``lidar``), attached by the encoder token cache
        # (wild_drive.training.encoder_cache): each sample then carries ``<kind>_tokens`` for its state after the transforms
        self.encoder_tokens: dict[str, Any] = {}

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def sample_seed(self, index: int) -> int:
        return int(np.random.SeedSequence([self.seed, self.epoch, index]).generate_state(1, dtype=np.uint64)[0] >> 1)

    def frame(self, record: Mapping[str, Any]):
        from wild_drive.data.orad3d import Sequence

        key = (record["split"], record["sequence"])
        if key not in self._sequences:
            self._sequences[key] = Sequence(self.root / record["split"] / record["sequence"], record["split"])
        return self._sequences[key].frame(int(record["timestamp"]))

    @staticmethod
    def obstacle_targets(frame) -> tuple[tuple[float, float] | None, np.ndarray | None]:
        """The labelled obstacle's ``(x, y)`` and the obstacles ahead as ``(K, 3)`` rows, from one read of the
        frame's ``labels/<ts>.json`` (:mod:`wild_drive.data.obstacle_location`); None for what the labels do not say."""
        from wild_drive.data.obstacle_location import obstacle_location, obstacle_roles

        labels, path = frame.labels(), frame.paths.get("labels", "labels")
        return obstacle_location(labels, path), obstacle_roles(labels, path)

    def frame_arrays(self, index: int) -> FrameArrays:
        """What sample ``index`` reads from its files: decoded once, then kept with ``cache_frames``."""
        if index in self._frames:
            return self._frames[index]
        frame = self.frame(self.records[index])
        where, roles = self.obstacle_targets(frame) if self.obstacle_location else (None, None)
        arrays = FrameArrays(
            calib=frame.calib,
            image=frame.image(),
            points=frame.points(),
            road=frame.freespace() if self.freespace else None,
            obstacle_xy=where,
            obstacle_roles=roles,
        )
        if self.cache_frames:
            self._frames[index] = arrays
        return arrays

    def __getitem__(self, index: int) -> dict:
        record = self.records[index]
        read = self.frame_arrays(index)
        calib = read.calib
        # copies of the arrays throughout: transforms may work in place, and a cached frame must stay as read
        image = torch.from_numpy(np.array(read.image, copy=True)).permute(2, 0, 1).float() / 255.0  # (3, H, W)
        image, cam_K = resize_image(image, calib.cam_K, self.image_size)
        road, where = read.road, read.obstacle_xy  # (H0, W0) bool or None; (x, y) or None
        sample = {
            "image": image,
            "freespace": None
            if road is None
            else resize_mask(torch.from_numpy(np.array(road, copy=True)), tuple(image.shape[-2:])),
            "obstacle_xy": None if where is None else torch.tensor(where, dtype=torch.float32),  # (2,)
            "obstacle_roles": None if read.obstacle_roles is None else torch.tensor(read.obstacle_roles),  # (K, 3)
            "points": torch.tensor(read.points, dtype=torch.float32),  # (N, 5) x, y, z, intensity, ring
            "cam_K": torch.as_tensor(cam_K, dtype=torch.float32),
            "cam_RT": torch.as_tensor(calib.cam_RT, dtype=torch.float32),
            "waypoints": torch.tensor(record["waypoints"], dtype=torch.float32),  # (T, 2)
            "waypoint_mask": torch.tensor(record["waypoint_mask"], dtype=torch.bool),  # (T,)
            "velocity": torch.tensor(record["velocity"], dtype=torch.float32),  # (2,)
            "action": ACTIONS.index(record["action"]),
            "caption": record["caption"],
            "labels": dict(record["labels"]),
            "weather": record["tags"]["weather"],
            "illumination": record["tags"]["illumination"],
            "sequence": record["sequence"],
            "timestamp": int(record["timestamp"]),
            "camera_present": True,
            "lidar_present": True,
        }
        seed = self.sample_seed(index)
        for i, transform in enumerate(self.transforms):
            sample = transform(sample, seed=seed + i)
        for kind, store in self.encoder_tokens.items():
            sample[f"{kind}_tokens"] = store.grid(index, sample)  # (H, W, D) the frozen encoder's output
        return sample
