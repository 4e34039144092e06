"""This project's checkpoints: read with ``torch.load(weights_only=True)`` (registry names and arguments are stored as
plain data, so no pickled code runs), checked to be wild-drive checkpoints, and the run's data options carried in them.

A checkpoint is a Lightning checkpoint whose ``hyper_parameters`` are ``WildDriveModule``'s arguments (``components``
first) and whose ``wild_drive`` entry (:class:`RunRecord`) holds the data options the model was trained with
(``image_size``, ``max_points``), so ``eval`` reproduces them.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import lightning as L

FORMAT = 1
# data options that change what a model sees (eval takes them from the checkpoint); the rest (batch size, workers,
# caching, training augmentations) do not change test predictions
MODEL_DATA_OPTIONS = ("image_size", "max_points")


class CheckpointError(ValueError):
    """A file that is not a readable wild-drive checkpoint: the message names it and the fault."""


def load_checkpoint(path: str | Path, what: str = "checkpoint") -> dict[str, Any]:
    """The checkpoint at ``path`` as a dict (weights only, on the CPU), or a :class:`CheckpointError` saying why not."""
    import torch

    from wild_drive.training.module import WildDriveModule

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    with path.open("rb") as fh:
        magic = fh.read(4)
    if magic != b"PK\x03\x04":  # torch.save writes a zip archive
        raise CheckpointError(
            f"{what} {path}: not a PyTorch checkpoint (not a zip archive: truncated or another format)"
        )
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError ... for a file it cannot read
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        fault = next((line for line in lines if "Unsupported global" in line), lines[0] if lines else "")
        if "Unsupported global" in fault:
            fault = f"it holds objects beyond plain data, which weights-only loading refuses: {fault}"
        raise CheckpointError(
            f"{what} {path}: not a readable checkpoint ({type(exc).__name__}: {fault[:300]})"
        ) from None
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise CheckpointError(f"{what} {path}: not a Lightning checkpoint (no state_dict)")
    hparams = checkpoint.get("hyper_parameters")
    accepted = set(inspect.signature(WildDriveModule.__init__).parameters) - {"self"}
    if not isinstance(hparams, dict) or "components" not in hparams or not set(hparams) <= accepted:
        names = sorted(hparams) if isinstance(hparams, dict) else hparams
        raise CheckpointError(
            f"{what} {path}: not a wild-drive checkpoint (its hyper_parameters {names} are not "
            "WildDriveModule's: another program's or another module's checkpoint)"
        )
    return checkpoint


def module_from_checkpoint(path: str | Path):
    """``WildDriveModule`` rebuilt from the registry names and arguments a checkpoint stores, with its weights."""
    from wild_drive.models.retired import without_retired
    from wild_drive.training.module import WildDriveModule

    checkpoint = load_checkpoint(path)
    hparams = checkpoint["hyper_parameters"]
    module = WildDriveModule(**{**hparams, "components": without_retired(hparams["components"], f"checkpoint {path}")})
    try:
        module.load_state_dict(checkpoint["state_dict"], strict=True)
    except RuntimeError as exc:
        raise CheckpointError(
            f"checkpoint {path}: its weights do not fit the model its hyper_parameters describe "
            f"({str(exc).splitlines()[0]})"
        ) from None
    return module, checkpoint


def data_options(checkpoint: dict[str, Any]) -> dict[str, Any]:
    """The model-facing data options a checkpoint was trained with ({} for one written before they were stored)."""
    record = checkpoint.get("wild_drive") or {}
    return {k: v for k, v in (record.get("data") or {}).items() if k in MODEL_DATA_OPTIONS}


class RunRecord(L.Callback):
    """Writes ``checkpoint["wild_drive"] = {"format", "data"}`` into every checkpoint of a run."""

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = {k: data.get(k) for k in MODEL_DATA_OPTIONS}

    def on_save_checkpoint(self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]) -> None:
        checkpoint["wild_drive"] = {"format": FORMAT, "data": dict(self.data)}
