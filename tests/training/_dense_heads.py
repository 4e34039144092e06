"""Helpers of the tests of the heads with dense targets (free space, obstacle) in the model."""

from __future__ import annotations

from pathlib import Path


def first_and_last(root: Path, **dataset_options):
    """A batch of the tiny world's first and last training frames, read with ``ORC2PDataset(**dataset_options)``."""
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset

    dataset = ORC2PDataset(root / "orc2p" / "training.jsonl", **dataset_options)
    return collate([dataset[0], dataset[len(dataset) - 1]])


def reached(part) -> bool:
    """Whether the last backward pass left a nonzero gradient on a parameter of ``part``."""
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in part.parameters())
