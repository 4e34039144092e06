"""Frozen encoders' outputs for every frame of a split, read instead of running the encoders (``data.encoder_cache``).

An :class:`EncoderTokens` store holds, for one split and each encoder it covers (``camera``, ``lidar``), the encoder's
output grid for every frame in every augmentation state that training gives a sample (``plain``, and ``mirrored``
when the split's transforms mirror), plus one grid for the dropped sensor: the output for a black image / an empty
cloud, which is what the encoder gives a sample whose sensor :class:`~wild_drive.data.corruptions.modality_drop.ModalityDrop`
dropped. A sample then carries ``camera_tokens`` (H_c, W_c, D) / ``lidar_tokens`` (H_l, W_l, D) and
``collate`` stacks them into ``batch.extras``; the model reads them in place of its encoders
(:meth:`wild_drive.training.model.WildDrive.encode`).

Only the transforms whose effect on the sensors the states cover are allowed (:func:`token_states`): a corruption,
or any other transform, means the encoders run. Each file carries the fingerprint of what made it (the encoder's
weights and options, the split, the code) and is written atomically: a file of another fingerprint, or a
leftover of an interrupted write, is never read (:func:`load`). The tokens are kept in bf16 when that holds them
exactly (VoxelNet's bf16 BEV CNN) and handed back in the encoder's own dtype.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

KINDS = ("camera", "lidar")
PLAIN, MIRRORED = "plain", "mirrored"
STORAGE_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}


def token_states(transforms: Iterable[Any]) -> tuple[str, ...] | None:
    """The augmentation states a split's samples can be in (``("plain",)`` or ``("plain", "mirrored")``), or None
    when a transform changes the sensors in a way no state covers (a corruption, an unknown callable): no cache."""
    from wild_drive.data.augment.mirror import Mirror
    from wild_drive.data.corruptions.modality_drop import ModalityDrop

    states = [PLAIN]
    for transform in transforms:
        if isinstance(transform, Mirror):
            if MIRRORED in states:  # twice mirrored is plain again, but one state flag does not say how often
                return None
            states.append(MIRRORED)
        elif not isinstance(transform, ModalityDrop):  # the drop is a mask on the cached tokens
            return None
    return tuple(states)


def state_of(sample: Mapping[str, Any]) -> str:
    return MIRRORED if sample.get("mirrored", False) else PLAIN


def exact_storage(grid: torch.Tensor) -> torch.Tensor:
    """``grid`` in bf16 when bf16 holds every value exactly (an output of a bf16 layer), else as it is."""
    if grid.dtype == torch.float32:
        narrow = grid.to(torch.bfloat16)
        if torch.equal(narrow.float(), grid):
            return narrow
    return grid


@dataclass
class EncoderTokens:
    """One encoder's tokens for one split: ``tokens`` (S, N, H, W, D) over ``states`` x frames, ``dropped``
    (H, W, D) for the dropped sensor, handed out in ``dtype``."""

    kind: str
    fingerprint: dict[str, Any]
    states: tuple[str, ...]
    tokens: torch.Tensor
    dropped: torch.Tensor
    dtype: torch.dtype

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"encoder tokens: kind must be one of {KINDS}, got {self.kind!r}")
        if self.tokens.dim() != 5 or self.tokens.shape[0] != len(self.states):
            raise ValueError(
                f"encoder tokens: tokens must be (S={len(self.states)}, N, H, W, D), got {tuple(self.tokens.shape)}"
            )
        if tuple(self.dropped.shape) != tuple(self.tokens.shape[2:]):
            raise ValueError(
                f"encoder tokens: dropped {tuple(self.dropped.shape)} is not one frame's grid "
                f"{tuple(self.tokens.shape[2:])}"
            )

    @property
    def frames(self) -> int:
        return int(self.tokens.shape[1])

    def grid(self, index: int, sample: Mapping[str, Any]) -> torch.Tensor:
        """(H, W, D) what the encoder gives sample ``index`` as transformed: its state's grid, or the dropped one."""
        if not bool(sample.get(f"{self.kind}_present", True)):
            return self.dropped.to(self.dtype, copy=True)  # a copy: the store stays as written
        state = state_of(sample)
        if state not in self.states:
            raise ValueError(f"encoder tokens: a {state} sample, but the {self.kind} cache holds {self.states} only")
        return self.tokens[self.states.index(state), index].to(self.dtype, copy=True)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Write the store at ``path`` atomically (a reader finds the whole file or none)."""
        from wild_drive.atomic import atomic_open

        payload = {
            "kind": self.kind,
            "fingerprint": dict(self.fingerprint),
            "states": list(self.states),
            "tokens": exact_storage(self.tokens),
            "dropped": exact_storage(self.dropped),
            "dtype": str(self.dtype).removeprefix("torch."),
        }
        with atomic_open(path, "wb") as fh:
            torch.save(payload, fh)


def load(path: str | Path, fingerprint: Mapping[str, Any], *, frames: int) -> EncoderTokens | None:
    """The store at ``path`` if it was made by ``fingerprint`` for ``frames`` frames, else None (absent, another
    encoder or split, unreadable: the caller builds it again). The tokens are memory-mapped, not read whole."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        payload = torch.load(path, map_location="cpu", mmap=True, weights_only=True)
    except Exception:  # noqa: BLE001  (a truncated or foreign file, whatever torch raises: not trusted, rebuilt)
        return None
    if not isinstance(payload, dict) or payload.get("fingerprint") != dict(fingerprint):
        return None
    if payload.get("dtype") not in STORAGE_DTYPES:
        return None
    try:
        store = EncoderTokens(
            kind=payload["kind"],
            fingerprint=payload["fingerprint"],
            states=tuple(payload["states"]),
            tokens=payload["tokens"],
            dropped=payload["dropped"],
            dtype=STORAGE_DTYPES[payload["dtype"]],
        )
    except (KeyError, TypeError, ValueError):
        return None
    return store if store.frames == frames else None
