"""Encoder tokens cached per encoder stage (``data.encoder_cache``): frozen encoders run once per frame, not every step.

A row that starts from an encoder stage (``encoders_from``) keeps its encoders fixed for all of phase 1, and phase 2
freezes them too, so their output for a frame depends only on the frame and its augmentation state. When the
training starts, :class:`EncoderTokenCache` gives the training and validation splits an
:class:`~wild_drive.data.encoder_tokens.EncoderTokens` store per encoder: read from its file when the file's
fingerprint is this one's (the encoder's weights, its options, the split's manifest and world, the states, the
precision and device, the code), else computed (each frame in each state, and the dropped sensor's input) and written
atomically. Every row of a seed that has the same encoder then reads the same file.

Where the files go: ``data.encoder_cache: auto`` keeps them beside the encoder stage's checkpoint
(``<folder of encoders_from>/encoder_tokens/<kind>-<split>-<digest>.pt``); a path names another folder; null (the
default) runs the encoders in every step. Nothing is cached for a split whose transforms include what no state covers
(a corruption: evaluation under a corruption runs the encoders), nor the LiDAR tokens when ``data.max_points``
subsamples clouds per batch, nor an encoder that trains in the phase.
"""

from __future__ import annotations

import copy
import hashlib
import logging
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import lightning as L
import torch

from wild_drive import fingerprint
from wild_drive.data.encoder_tokens import (
    MIRRORED,
    EncoderTokens,
    exact_storage,
    load,
    token_states,
)

log = logging.getLogger(__name__)

SPLITS = ("training", "validation")  # what training reads; the test split is evaluation's, which runs the encoders


def weights_digest(module: torch.nn.Module) -> str:
    """16 hex digits over a module's parameters and buffers (names, dtypes, shapes, values)."""
    h = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        value = tensor.detach().cpu().contiguous()
        h.update(f"{name}\0{value.dtype}\0{tuple(value.shape)}\0".encode())
        h.update(value.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def token_fingerprint(
    kind: str,
    encoder_cfg: Any,
    encoder: torch.nn.Module,
    dataset,
    split: str,
    states: tuple[str, ...],
    precision: str,
    device: torch.device,
) -> dict[str, Any]:
    """What one store's tokens depend on (:func:`wild_drive.fingerprint.make`): a file of another is not read."""
    config = {
        "kind": kind,
        "encoder": encoder_cfg,
        "split": split,
        "states": list(states),
        "image_size": list(dataset.image_size) if dataset.image_size else None,
        "precision": str(precision),
        "device": device.type,
    }
    inputs = {
        "weights": weights_digest(encoder),
        "manifest": fingerprint.input_digest(dataset.manifest_path),
        "root": fingerprint.input_digest(dataset.root),
    }
    return fingerprint.make("encoder_tokens", config, inputs)


def run_encoder(kind: str, encoder: torch.nn.Module, batch) -> torch.Tensor:
    """(B, H, W, D) as :func:`wild_drive.models.scene.encode_scene` calls the encoder."""
    return encoder(batch.image) if kind == "camera" else encoder(batch.points, batch.points_mask)


def dropped_input(kind: str, image_shape: tuple[int, ...], device: torch.device):
    """The encoder's input for one sample whose sensor ModalityDrop dropped: a black image, an empty cloud (one padding
    slot, masked out, as ``collate`` pads it)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        image=torch.zeros(1, *image_shape, device=device),
        points=torch.zeros(1, 1, 4, device=device),
        points_mask=torch.zeros(1, 1, dtype=torch.bool, device=device),
    )


def compute_tokens(
    kind: str,
    encoder: torch.nn.Module,
    dataset,
    states: tuple[str, ...],
    *,
    made_by: dict,
    collate_fn: Callable,
    batch_size: int,
    device: torch.device,
    context: Callable[[], AbstractContextManager],
) -> EncoderTokens:
    """Every frame of ``dataset`` in every state through ``encoder`` (in eval mode, under ``context``), in batches
    as training forms them, and the dropped sensor's grid."""
    from wild_drive.data.augment.mirror import Mirror

    view = copy.copy(dataset)  # shares the decoded-frame cache; its own transforms and no tokens
    view.encoder_tokens = {}
    was_training = encoder.training
    encoder.eval()
    per_state = []
    try:
        with torch.no_grad():
            for state in states:
                view.transforms = [Mirror(p=1.0)] if state == MIRRORED else []
                grids = []
                for start in range(0, len(view), batch_size):
                    batch = collate_fn([view[i] for i in range(start, min(start + batch_size, len(view)))]).to(device)
                    with context():
                        out = run_encoder(kind, encoder, batch)  # (b, H, W, D)
                    grids.append(exact_storage(out.cpu()))
                per_state.append(grids)
            with context():
                dropped = run_encoder(kind, encoder, dropped_input(kind, tuple(view[0]["image"].shape), device))[
                    0
                ].cpu()
    finally:
        encoder.train(was_training)
    dtype = dropped.dtype
    chunks = [g for grids in per_state for g in grids]
    narrow = all(g.dtype == chunks[0].dtype for g in chunks)
    tokens = torch.stack(
        [torch.cat([g if narrow else g.to(dtype) for g in grids]) for grids in per_state]
    )  # (S, N, H, W, D)
    return EncoderTokens(kind=kind, fingerprint=made_by, states=states, tokens=tokens, dropped=dropped, dtype=dtype)


class EncoderTokenCache(L.Callback):
    """At the start of fitting, attach the frozen encoders' token stores to the training and validation datasets."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        attach_tokens(
            pl_module,
            trainer.datamodule,
            self.folder,
            precision=str(trainer.precision),
            context=trainer.precision_plugin.train_step_context,
        )


def cached_kinds(module, datamodule) -> list[str]:
    """The encoders whose tokens may be cached: present, fixed for the whole phase (an encoder stage's in phase 1,
    every one in phase 2), and for the LiDAR no per-batch subsampling of the clouds."""
    model = module.model
    if not (module.phase == 2 or module.phase1_encoders_given) or datamodule.corruption:
        return []
    kinds = []
    if model.camera_encoder is not None:  # a frozen pretrained camera's projection is fixed with the rest
        kinds.append("camera")
    if model.lidar_encoder is not None and datamodule.max_points is None:
        kinds.append("lidar")
    return kinds


def attach_tokens(
    module, datamodule, folder: Path, *, precision: str, context: Callable[[], AbstractContextManager]
) -> None:
    from wild_drive.data.collate import Collate

    kinds = cached_kinds(module, datamodule)
    device = module.device
    for split in SPLITS:
        dataset = datamodule.datasets.get(split)
        if dataset is None or not kinds:
            continue
        states = token_states(dataset.transforms)
        if states is None:
            log.info(
                "encoder tokens: %s's transforms %s are not all cacheable: its encoders run", split, dataset.transforms
            )
            continue
        for kind in kinds:
            encoder = getattr(module.model, f"{kind}_encoder")
            wanted = token_fingerprint(
                kind,
                module.hparams["components"][f"{kind}_encoder"],
                encoder,
                dataset,
                split,
                states,
                precision,
                device,
            )
            path = folder / f"{kind}-{split}-{fingerprint.digest(wanted)}.pt"
            store = load(path, wanted, frames=len(dataset))
            if store is None:
                store = compute_tokens(
                    kind,
                    encoder,
                    dataset,
                    states,
                    made_by=wanted,
                    collate_fn=Collate(max_points=datamodule.max_points, seed=datamodule.seed),
                    batch_size=datamodule.batch_size,
                    device=device,
                    context=context,
                )
                store.save(path)
                store = load(path, wanted, frames=len(dataset))  # memory-mapped from the file just written
                log.info("encoder tokens: %s %s computed into %s", kind, split, path)
            else:
                log.info("encoder tokens: %s %s read from %s", kind, split, path)
            dataset.encoder_tokens[kind] = store


def encoder_cache(cfg, module, datamodule) -> EncoderTokenCache | None:
    """The callback for ``data.encoder_cache`` (module docstring), or None where nothing would be cached."""
    option = datamodule.encoder_cache
    if option in (None, "") or not cached_kinds(module, datamodule):
        return None
    if option == "auto":
        stage = cfg.get("encoders_from")
        if not stage:
            log.info(
                "data.encoder_cache=auto keeps the tokens beside encoders_from, which this run has not: "
                "its encoders run every step"
            )
            return None
        return EncoderTokenCache(Path(str(stage)).parent / "encoder_tokens")
    return EncoderTokenCache(Path(str(option)))
