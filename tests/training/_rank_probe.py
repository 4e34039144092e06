"""A callback the DDP test adds through the config: each rank writes what it computed and holds to ``rank<R>.pt``."""

from __future__ import annotations

from pathlib import Path

import torch
from lightning.pytorch.callbacks import Callback


class RankProbe(Callback):
    """Per rank: every training step's and validation batch's (loss, batch size) as this rank computed them (before any
    reduction), and the module's parameters at the end of fitting."""

    def __init__(self, out_dir: str) -> None:
        self.out_dir = Path(out_dir)
        self.train: list[tuple[int, float, int]] = []  # (global step, loss, batch size)
        self.val: list[tuple[float, int]] = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.train.append((int(trainer.global_step), float(outputs["loss"]), int(batch.size)))

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0) -> None:
        if not trainer.sanity_checking:
            self.val.append((float(outputs), int(batch.size)))

    def on_fit_end(self, trainer, pl_module) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        # parameters: batch-norm statistics are each rank's own without sync_batchnorm (CUDA only)
        state = {k: v.detach().cpu().clone() for k, v in pl_module.named_parameters()}
        torch.save(
            {"world_size": trainer.world_size, "train": self.train, "val": self.val, "state": state},
            self.out_dir / f"rank{trainer.global_rank}.pt",
        )
