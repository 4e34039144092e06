"""Per-component compute dtypes (``head_dtype``, ``bev_dtype``): ``auto`` is bf16 where the hardware is fast at it.

These set the dtype of a component's own heavy matmuls / convolutions whatever the trainer's precision, so the
tiny default in ``32-true`` on a CPU with AMX still runs its two largest kernels (the LM head over Qwen2.5's
vocabulary, the VoxelNet BEV CNN) in bf16, while everything else stays fp32.
"""

from __future__ import annotations

import torch

COMPUTE_DTYPES = ("auto", "float32", "bfloat16")


def bf16_is_fast(device: torch.device) -> bool:
    """Whether bf16 matmuls have hardware support on ``device`` (CUDA bf16, or a CPU with AVX512-BF16 / AMX)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    if device.type == "cpu":
        probes = (
            getattr(torch.cpu, "_is_avx512_bf16_supported", None),
            getattr(torch.cpu, "_is_amx_tile_supported", None),
        )
        return any(bool(probe()) for probe in probes if probe is not None)
    return False


def resolve_compute_dtype(name: str, device: torch.device, *, option: str) -> torch.dtype:
    """``auto`` / ``float32`` / ``bfloat16`` -> the dtype (``auto``: bf16 where :func:`bf16_is_fast`, else fp32).

    ``option`` names the config key in the error for an unknown name."""
    if name not in COMPUTE_DTYPES:
        raise ValueError(f"{option} must be one of {COMPUTE_DTYPES}, got {name!r}")
    if name == "auto":
        return torch.bfloat16 if bf16_is_fast(device) else torch.float32
    return getattr(torch, name)
