"""A gather-scatter sparse 3D convolution (spconv's ``SparseConv3d`` semantics) in plain torch, for CPUs and GPUs.

A *rulebook* lists, for each of the kernel's offsets, the pairs (active input site, output site) that the offset
joins; the output's active sites are every site whose kernel window holds an active input (a regular sparse
convolution: the set dilates at stride 1 and shrinks where it is strided). The convolution is then one gather, one
``(P_k, C_in) @ (C_in, C_out)`` product and one scatter-add per offset, so its cost is the pairs, not the grid.
The rulebook is read off a dense grid of input row numbers (a lookup per output site and offset, no hashing or
sorting); everything is differentiable (``index_select``, matmuls, ``index_add_``), so it trains on a CPU too.

Thin per-offset products run far below a dense convolution's rate, so a layer whose pairs are more than
``DENSE_ABOVE`` of the dense grid's products (the active set has dilated to most of the grid) runs as a dense
``conv3d`` read at the active sites instead: the same values, fewer seconds (``docs/voxelnet.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

DENSE_ABOVE = 0.2  # pairs / dense products: about the sparse kernel's rate over conv3d's (bench_conv3d_middle.py)


@dataclass(frozen=True)
class Rulebook:
    """Output sites ``out_coords (V', 4)`` [batch, z, y, x] (batch-major raster order) on a grid of ``out_shape``
    (D', H', W'); ``pairs[k]`` the ``(input rows, output rows)`` that kernel offset k joins (offsets in torch's weight
    order, ``kz * kh * kw + ky * kw + kx``; output rows ascending)."""

    out_coords: torch.Tensor
    out_shape: tuple[int, int, int]
    pairs: tuple[tuple[torch.Tensor, torch.Tensor], ...]


def _out_shape(shape, kernel, stride, padding) -> tuple[int, int, int]:
    out = tuple((n + 2 * p - k) // s + 1 for n, k, s, p in zip(shape, kernel, stride, padding))
    if min(out) <= 0:
        raise ValueError(
            f"sparse conv: a {shape} grid with kernel {kernel}, stride {stride}, padding {padding} is empty"
        )
    return out  # type: ignore[return-value]


def _scatter(values: torch.Tensor, coords: torch.Tensor, batch: int, shape, fill: float = 0.0) -> torch.Tensor:
    """``values (V, ...)`` at ``coords (V, 4)`` -> a ``(B, D, H, W, ...)`` grid, ``fill`` elsewhere."""
    grid = values.new_full((batch, *shape, *values.shape[1:]), fill)
    b, z, y, x = coords.unbind(1)
    grid[b, z, y, x] = values
    return grid


def window_counts(coords: torch.Tensor, shape, batch: int, *, kernel, stride, padding) -> torch.Tensor:
    """``(B, D', H', W')`` active inputs in each output site's window: the sites with one or more are the output's
    active set, and their sum is the rulebook's number of pairs."""
    occupancy = _scatter(torch.ones(len(coords), device=coords.device), coords, batch, shape)  # (B, D, H, W)
    ones = occupancy.new_ones(1, 1, *kernel)
    return nn.functional.conv3d(occupancy[:, None], ones, stride=stride, padding=padding)[:, 0].round()


def build_rulebook(
    coords: torch.Tensor,
    shape: tuple[int, int, int],
    batch: int,
    *,
    kernel: tuple[int, int, int],
    stride: tuple[int, int, int],
    padding: tuple[int, int, int],
    reached: torch.Tensor | None = None,
) -> Rulebook:
    """The rulebook of a convolution over the active sites ``coords (V, 4)`` [batch, z, y, x] of ``batch`` grids of
    ``shape`` (D, H, W): input i meets output o through offset k where ``i = o * stride - padding + k``.
    ``reached``: the output's active sites ``(B, D', H', W')`` where already known (:func:`window_counts` > 0)."""
    out_shape = _out_shape(shape, kernel, stride, padding)
    padded = [n + 2 * p for n, p in zip(shape, padding)]
    rows = torch.full((batch, *padded), -1, dtype=torch.long, device=coords.device)  # input row at each padded site
    b, z, y, x = coords.long().unbind(1)
    rows[b, z + padding[0], y + padding[1], x + padding[2]] = torch.arange(len(coords), device=coords.device)
    if reached is None:
        reached = nn.functional.max_pool3d((rows >= 0).float()[:, None], kernel, stride)[:, 0] > 0  # (B, D', H', W')
    out_coords = reached.nonzero()  # (V', 4)
    corner = out_coords[:, 1:] * torch.tensor(stride, device=coords.device)  # o * stride: the window's padded origin
    pairs = []
    for kz in range(kernel[0]):
        for ky in range(kernel[1]):
            for kx in range(kernel[2]):
                found = rows[out_coords[:, 0], corner[:, 0] + kz, corner[:, 1] + ky, corner[:, 2] + kx]  # (V',)
                hit = (found >= 0).nonzero()[:, 0]
                pairs.append((found[hit], hit))
    return Rulebook(out_coords=out_coords, out_shape=out_shape, pairs=tuple(pairs))


def sparse_conv3d(features: torch.Tensor, book: Rulebook, weight: torch.Tensor) -> torch.Tensor:
    """``features (V, C_in)`` at the rulebook's input sites, ``weight (C_out, C_in, kd, kh, kw)`` (``nn.Conv3d``'s)
    -> ``(V', C_out)`` at ``book.out_coords`` (no bias)."""
    per_offset = weight.flatten(2).permute(2, 1, 0).to(features.dtype)  # (K, C_in, C_out)
    out = features.new_zeros(len(book.out_coords), weight.shape[0])
    for k, (rows_in, rows_out) in enumerate(book.pairs):
        if len(rows_in):
            out.index_add_(0, rows_out, features.index_select(0, rows_in) @ per_offset[k])  # (P_k, C_out) scattered
    return out


def conv3d_sites(
    features: torch.Tensor,
    coords: torch.Tensor,
    shape: tuple[int, int, int],
    batch: int,
    weight: torch.Tensor,
    *,
    stride,
    padding,
) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int, int]]:
    """One sparse convolution layer: ``features (V, C_in)`` at ``coords (V, 4)`` -> ``(V', C_out)`` at the output's
    active sites ``(V', 4)`` and the output grid's shape; gather-scatter, or dense where the pairs are most of the grid
    (``DENSE_ABOVE``)."""
    kernel = tuple(weight.shape[2:])
    counts = window_counts(coords, shape, batch, kernel=kernel, stride=stride, padding=padding)  # (B, D', H', W')
    reached = counts > 0
    if float(counts.sum()) <= DENSE_ABOVE * counts.numel() * counts.new_tensor(kernel).prod():
        book = build_rulebook(coords, shape, batch, kernel=kernel, stride=stride, padding=padding, reached=reached)
        return sparse_conv3d(features, book, weight), book.out_coords, book.out_shape
    volume = _scatter(features, coords, batch, shape).permute(0, 4, 1, 2, 3)  # (B, C_in, D, H, W)
    out = nn.functional.conv3d(
        volume, weight.to(features.dtype), stride=stride, padding=padding
    )  # (B, C_out, D', H', W')
    out_coords = reached.nonzero()
    b, z, y, x = out_coords.unbind(1)
    return out.permute(0, 2, 3, 4, 1)[b, z, y, x], out_coords, tuple(out.shape[2:])  # type: ignore[return-value]
