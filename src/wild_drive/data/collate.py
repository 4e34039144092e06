"""``collate(samples) -> Batch``: stack ``ORC2PDataset`` samples, pad point clouds with a mask.

Points arrive (N_i, 5) with the ring index last; the batch keeps x, y, z, intensity (B, N, 4),
zero-padded to the largest cloud (at least one slot, so an all-LiDAR-dropped batch still has shape
(B, 1, 4) with an all-False mask). With ``max_points`` a larger cloud is randomly subsampled,
seeded by ``seed`` and the samples' timestamps, so a batch is reproducible. ``extras`` carries
``availability`` (B,) long, the router's phase-2 target ([lidar-only, camera-only, both] = 0, 1, 2;
-1 where neither modality is present) and, when a sample has a free-space mask, ``freespace`` (B, H, W)
float (zeros where a sample has none) with ``freespace_present`` (B,) bool; when a sample has an obstacle
location, ``obstacle_xy`` (B, 2) float (NaN where there is no obstacle or no location) with
``obstacle_present`` (B,) bool (the sample has a location target, NaN or not); when a sample lists the obstacles
ahead, ``obstacle_roles`` (B, K, 3) x, y, role code (rows of code 0 pad) with ``obstacle_roles_present`` (B,) bool;
when the samples carry a frozen encoder's cached output, ``camera_tokens`` (B, H_c, W_c, D) / ``lidar_tokens``
(B, H_l, W_l, D).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from wild_drive.batch import Batch


def _availability(camera: bool, lidar: bool) -> int:
    from wild_drive.data.corruptions.base import availability_label

    return availability_label(camera, lidar) if (camera or lidar) else -1


def pad_points(
    clouds: Sequence[torch.Tensor], max_points: int | None, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Clouds (N_i, >=4) -> points (B, N, 4) zero-padded and mask (B, N) bool."""
    kept = []
    for cloud in clouds:
        cloud = cloud[:, :4]
        if max_points is not None and len(cloud) > max_points:
            cloud = cloud[torch.randperm(len(cloud), generator=generator)[:max_points].sort().values]
        kept.append(cloud)
    n = max(1, max(len(c) for c in kept))
    points = torch.zeros(len(kept), n, 4)
    mask = torch.zeros(len(kept), n, dtype=torch.bool)
    for i, cloud in enumerate(kept):  # B copies, not per-point work
        points[i, : len(cloud)] = cloud
        mask[i, : len(cloud)] = True
    return points, mask


def collate(samples: Sequence[dict], *, max_points: int | None = None, seed: int = 0) -> Batch:
    if not samples:
        raise ValueError("collate: no samples")
    sizes = {tuple(s["image"].shape) for s in samples}
    if len(sizes) > 1:
        raise ValueError(f"collate: images of different sizes {sorted(sizes)}; give ORC2PDataset an image_size")
    generator = torch.Generator().manual_seed(
        (int(seed) * 1_000_003 + sum(int(s["timestamp"]) for s in samples)) % (2**63)
    )
    points, points_mask = pad_points([s["points"] for s in samples], max_points, generator)
    camera = [bool(s["camera_present"]) for s in samples]
    lidar = [bool(s["lidar_present"]) for s in samples]
    extras = {"availability": torch.tensor(list(map(_availability, camera, lidar)), dtype=torch.long)}
    masks = [s.get("freespace") for s in samples]
    if any(m is not None for m in masks):
        blank = torch.zeros(samples[0]["image"].shape[-2:])
        extras["freespace"] = torch.stack([blank if m is None else m for m in masks])  # (B, H, W)
        extras["freespace_present"] = torch.tensor([m is not None for m in masks])
    located = [s.get("obstacle_xy") for s in samples]
    if any(xy is not None for xy in located):
        nowhere = torch.full((2,), float("nan"))
        extras["obstacle_xy"] = torch.stack([nowhere if xy is None else xy for xy in located])  # (B, 2)
        extras["obstacle_present"] = torch.tensor([xy is not None for xy in located])
    listed = [s.get("obstacle_roles") for s in samples]
    if any(rows is not None for rows in listed):
        width = max(1, max(len(rows) for rows in listed if rows is not None))
        roles = torch.zeros(len(samples), width, 3)  # (B, K, 3) x, y, role code; code 0 pads
        for i, rows in enumerate(listed):
            if rows is not None:
                roles[i, : len(rows)] = rows
        extras["obstacle_roles"] = roles
        extras["obstacle_roles_present"] = torch.tensor([rows is not None for rows in listed])
    for kind in ("camera", "lidar"):  # a frozen encoder's cached output (wild_drive.data.encoder_tokens)
        grids = [s.get(f"{kind}_tokens") for s in samples]
        if any(g is None for g in grids) != all(g is None for g in grids):
            raise ValueError(f"collate: some samples carry cached {kind} tokens and some do not")
        if grids[0] is not None:
            extras[f"{kind}_tokens"] = torch.stack(grids)  # (B, H, W, D)
    return Batch(
        image=torch.stack([s["image"] for s in samples]),  # (B, 3, H, W)
        points=points,  # (B, N, 4)
        points_mask=points_mask,  # (B, N)
        cam_K=torch.stack([s["cam_K"] for s in samples]),  # (B, 3, 3)
        cam_RT=torch.stack([s["cam_RT"] for s in samples]),  # (B, 4, 4)
        camera_present=torch.tensor(camera),
        lidar_present=torch.tensor(lidar),
        waypoints=torch.stack([s["waypoints"] for s in samples]),  # (B, T, 2)
        waypoint_mask=torch.stack([s["waypoint_mask"] for s in samples]),
        velocity=torch.stack([s["velocity"] for s in samples]),  # (B, 2)
        action=torch.tensor([int(s["action"]) for s in samples], dtype=torch.long),
        caption=[s["caption"] for s in samples],
        labels=[s["labels"] for s in samples],
        sequence=[s["sequence"] for s in samples],
        timestamp=[int(s["timestamp"]) for s in samples],
        weather=[s["weather"] for s in samples],
        illumination=[s["illumination"] for s in samples],
        extras=extras,
    )


class Collate:
    """A picklable ``collate`` with fixed options, for ``DataLoader(collate_fn=Collate(max_points=...))``."""

    def __init__(self, *, max_points: int | None = None, seed: int = 0) -> None:
        self.max_points = max_points
        self.seed = seed

    def __call__(self, samples: Sequence[dict]) -> Batch:
        return collate(samples, max_points=self.max_points, seed=self.seed)
