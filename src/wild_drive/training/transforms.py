"""The load-time transforms of a split: an optional named corruption, then the modality drop."""

from __future__ import annotations

from typing import Any


def make_transforms(*, corruption: dict[str, Any] | None, modality_drop: bool) -> list:
    """``corruption``: ``{"name": ..., "severity": 1-5}`` (evaluation under sensor degradation);
    ``modality_drop``: the paper's camera-only / LiDAR-only / both augmentation (phase 2)."""
    from wild_drive.data.corruptions.base import build_corruption
    from wild_drive.data.corruptions.modality_drop import ModalityDrop

    transforms: list = []
    if corruption:
        transforms.append(build_corruption(**corruption))
    if modality_drop:
        transforms.append(ModalityDrop())
    return transforms
