"""Callbacks of our own (the standard ones come from Lightning through ``conf/callbacks``)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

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


def duration(seconds: float) -> str:
    """``seconds`` as a reader says it: ``45 s``, ``12 min 05 s``, ``1 h 02 min``."""
    whole = max(0, round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours} h {minutes:02d} min"
    return f"{minutes} min {secs:02d} s" if minutes else f"{secs} s"


class LineProgress(L.Callback):
    """One plain line per epoch (and every ``every_n_steps`` steps when > 0) with the step rate and an ETA, printed
    only when stdout is not a terminal: a log file or a pipe gets no rich bar, which draws on a terminal only.

    The rate is wall time since the fit began (its validation included) over the steps done since then, so the ETA
    is what is left of ``trainer.estimated_stepping_batches`` at that rate. The line names the run folder's last
    part (``phase1``, ``phase2``: ``run_phase`` gives each phase its own)."""

    def __init__(self, every_n_steps: int = 0) -> None:
        if every_n_steps < 0:
            raise ValueError(f"LineProgress: every_n_steps must be >= 0, got {every_n_steps}")
        self.every_n_steps = int(every_n_steps)
        self._start: tuple[float, int] | None = None

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._start = (time.perf_counter(), trainer.global_step)

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, *_: object) -> None:
        if self.every_n_steps and trainer.global_step % self.every_n_steps == 0:
            self._print(trainer)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._print(trainer)

    def _print(self, trainer: L.Trainer) -> None:
        if self._start is None or not trainer.is_global_zero or sys.stdout.isatty():
            return
        began, first_step = self._start
        steps, elapsed = trainer.global_step - first_step, time.perf_counter() - began
        total = trainer.estimated_stepping_batches
        rate = steps / elapsed if steps and elapsed > 0 else 0.0
        left = f"ETA {duration((total - trainer.global_step) / rate)}" if rate and math.isfinite(total) else "ETA ?"
        where = Path(trainer.default_root_dir).name
        epochs = trainer.max_epochs if trainer.max_epochs and trainer.max_epochs > 0 else "?"
        total_text = int(total) if math.isfinite(total) else "?"
        print(
            f"{where} epoch {trainer.current_epoch + 1}/{epochs}: step {trainer.global_step}/{total_text}, "
            f"{rate:.2f} steps/s, {duration(elapsed)} so far, {left}",
            flush=True,
        )
