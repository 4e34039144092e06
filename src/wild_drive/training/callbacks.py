"""Callbacks of our own (the standard ones come from Lightning through ``conf/callbacks``)."""

from __future__ import annotations

import lightning as L


class InterruptAtEpoch(L.Callback):
    """Interrupt training as Ctrl+C would, at the start of epoch ``epoch`` (0-based).

    For resume drills and tests: the checkpoints of the finished epochs are on disk, the process
    exits non-zero, and ``ckpt_path=last`` continues the run.
    """

    def __init__(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.current_epoch == self.epoch:
            raise KeyboardInterrupt(f"InterruptAtEpoch({self.epoch})")
