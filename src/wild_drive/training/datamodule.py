"""LightningDataModule over OR-C2P manifests (``<manifest_dir>/{training,validation,testing}.jsonl``).

Transforms are applied per sample at load time: an optional named corruption (evaluation under
sensor degradation), the training split's ``augmentations`` (for example ``[mirror]``), and the paper's
modality drop (camera-only / LiDAR-only / both, p = 1/3 each), which phase 2 turns on for its training
and validation sets. With ``encoder_cache`` a training run whose encoders are frozen reads their outputs from a cache
(:mod:`wild_drive.training.encoder_cache`) instead of running them in every step.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import lightning as L
from torch.utils.data import DataLoader

from wild_drive.training.sampler import EpochSeededSampler

SPLITS = {"fit": "training", "validate": "validation", "test": "testing"}


class ORC2PDataModule(L.LightningDataModule):
    def __init__(
        self,
        *,
        manifest_dir: str,
        batch_size: int = 8,
        num_workers: int = 0,
        seed: int = 0,
        max_points: int | None = None,
        modality_drop: bool = False,
        corruption: dict[str, Any] | None = None,
        test_split: str = "testing",
        image_size: tuple[int, int] | None = None,
        augmentations: list[Any] | None = None,
        freespace: bool = False,
        obstacle_location: bool = False,
        cache_frames: bool = False,
        encoder_cache: str | None = None,
    ) -> None:
        super().__init__()
        self.manifest_dir = Path(manifest_dir)
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self.max_points, self.modality_drop, self.corruption = max_points, modality_drop, corruption
        self.test_split, self.image_size = test_split, image_size
        self.augmentations = list(augmentations or [])
        self.freespace = freespace  # load the gt_image masks (a free-space head trains on them)
        self.obstacle_location = (
            obstacle_location  # load the labelled obstacle's location (an obstacle head trains on it)
        )
        self.cache_frames = cache_frames  # keep decoded frames in memory after their first read (ORC2PDataset)
        # where frozen encoders' tokens are cached (None: not; "auto": beside encoders_from); the training run attaches
        # them to the training and validation datasets (wild_drive.training.encoder_cache)
        self.encoder_cache = encoder_cache
        self.datasets: dict[str, Any] = {}

    def manifest(self, split: str) -> Path:
        path = self.manifest_dir / f"{split}.jsonl"
        if not path.is_file():
            raise FileNotFoundError(
                f"OR-C2P manifest {path} does not exist: build it with "
                f"`python -m wild_drive.build root=<ORAD-3D root> out_dir={self.manifest_dir}`"
            )
        return path

    def _transforms(self, split: str) -> list:
        """Transform specs for ``ORC2PDataset`` (its ``build_transforms`` turns them into callables):
        the named corruption, the training split's augmentations, then the modality drop, a training-time
        augmentation (phase 2: train and validation only)."""
        specs: list = [dict(self.corruption)] if self.corruption else []
        if split == "training" and split != self.test_split:  # never on the split being evaluated
            specs.extend(self.augmentations)
        if self.modality_drop and split != self.test_split:
            specs.append("modality_drop")
        return specs

    def dataset(self, split: str):
        if split not in self.datasets:
            from wild_drive.data.dataset import ORC2PDataset

            self.datasets[split] = ORC2PDataset(
                self.manifest(split),
                transforms=self._transforms(split),
                seed=self.seed,
                image_size=self.image_size,
                freespace=self.freespace,
                obstacle_location=self.obstacle_location,
                cache_frames=self.cache_frames,
            )
        return self.datasets[split]

    def setup(self, stage: str | None = None) -> None:
        if stage in (None, "fit"):
            self.dataset("training")
            self.dataset("validation")
        if stage in (None, "test", "predict"):
            self.dataset(self.test_split)
        if stage == "validate":
            self.dataset("validation")

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        from wild_drive.data.collate import collate

        data = self.dataset(split)
        return DataLoader(
            data,
            batch_size=self.batch_size,
            sampler=EpochSeededSampler(len(data), seed=self.seed, shuffle=shuffle, dataset=data),
            num_workers=self.num_workers,
            collate_fn=partial(collate, max_points=self.max_points, seed=self.seed),
            # not persistent: workers must see the dataset's epoch (per-epoch transform seeds)
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("training", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("validation", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_split, shuffle=False)
