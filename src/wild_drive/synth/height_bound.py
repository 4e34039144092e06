"""Upper bounds of a height grid's bilinear surface over cell ranges: a max pyramid for the ray marcher.

Level 0 holds, for each cell ``(iy, ix)``, the highest of the four grid values that bilinear interpolation in that
cell reads; level k the highest over ``2^k x 2^k`` level-0 cells. A range of cells no wider than ``2^k`` in either
direction lies in at most 2 x 2 tiles of level k, so :meth:`MaxPyramid.bound` answers with four look-ups whatever
the range's size. The marcher skips the samples of a block of distances whose segment stays above that bound: they
cannot cross the ground, so the marcher finds the same crossings from fewer height evaluations.
"""

from __future__ import annotations

import numpy as np


class MaxPyramid:
    def __init__(self, grid: np.ndarray) -> None:
        if grid.ndim != 2 or min(grid.shape) < 2:
            raise ValueError(f"MaxPyramid needs a 2-D grid of at least 2 x 2 values, got shape {grid.shape}")
        level = np.maximum(np.maximum(grid[:-1, :-1], grid[1:, :-1]), np.maximum(grid[:-1, 1:], grid[1:, 1:]))
        levels = [level]  # (H - 1, W - 1): one entry per interpolation cell
        while max(level.shape) > 1:
            h, w = (level.shape[0] + 1) // 2 * 2, (level.shape[1] + 1) // 2 * 2
            padded = np.full((h, w), -np.inf, dtype=level.dtype)
            padded[: level.shape[0], : level.shape[1]] = level
            level = padded.reshape(h // 2, 2, w // 2, 2).max(axis=(1, 3))
            levels.append(level)
        self.top = len(levels) - 1
        self.widths = np.array([lv.shape[1] for lv in levels], dtype=np.int64)
        self.offsets = np.cumsum([0] + [lv.size for lv in levels[:-1]]).astype(np.int64)
        self.flat = np.concatenate([lv.ravel() for lv in levels])

    def bound(self, ix0: np.ndarray, iy0: np.ndarray, ix1: np.ndarray, iy1: np.ndarray) -> np.ndarray:
        """(N,) the highest surface point over cells ``ix0..ix1`` x ``iy0..iy1`` (inclusive int ranges, ix0 <= ix1)."""
        extent = np.maximum(ix1 - ix0, iy1 - iy0)
        k = np.minimum(np.frexp(extent.astype(np.float64))[1], self.top)  # the smallest k with 2^k > extent
        base, width = self.offsets[k], self.widths[k]
        jx0, jx1 = np.right_shift(ix0, k), np.right_shift(ix1, k)
        jy0, jy1 = np.right_shift(iy0, k), np.right_shift(iy1, k)
        flat = self.flat
        return np.maximum(
            np.maximum(flat[base + jy0 * width + jx0], flat[base + jy0 * width + jx1]),
            np.maximum(flat[base + jy1 * width + jx0], flat[base + jy1 * width + jx1]),
        )
