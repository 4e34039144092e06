"""The checkpoint callback of conf/callbacks: a run folder copied elsewhere resumes into its own last.ckpt."""

from __future__ import annotations

import shutil

import lightning as L
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from lightning.pytorch.demos.boring_classes import BoringModel

from wild_drive.config import config_dir


class Logged(BoringModel):
    def validation_step(self, batch, batch_idx):
        loss = self.step(batch)
        self.log("val/loss", loss)
        return loss


def _fit(dirpath, epochs: int, ckpt_path=None) -> None:
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=smoke"])
    callback = instantiate(cfg.callbacks.model_checkpoint, dirpath=str(dirpath / "checkpoints"))
    torch.manual_seed(0)
    trainer = L.Trainer(
        max_epochs=epochs,
        limit_train_batches=2,
        limit_val_batches=1,
        callbacks=[callback],
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=str(dirpath),
    )
    trainer.fit(Logged(), ckpt_path=ckpt_path, weights_only=False)


def test_a_copied_run_resumes_into_its_own_last_checkpoint(tmp_path):
    first, moved = tmp_path / "first", tmp_path / "moved"
    _fit(first, epochs=1)
    shutil.copytree(first, moved)
    _fit(moved, epochs=2, ckpt_path=str(moved / "checkpoints" / "last.ckpt"))
    names = sorted(p.name for p in (moved / "checkpoints").iterdir())
    assert "last-v1.ckpt" not in names, names
    last = torch.load(moved / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert last["epoch"] == 1  # the resumed run's second epoch (0-based), not the copied first one
