"""The ray marcher's skip test: the max pyramid bounds the bilinear surface, and skipping finds the same hits."""

from __future__ import annotations

import numpy as np
import pytest

from wild_drive.synth import raycast
from wild_drive.synth.height_bound import MaxPyramid


def _cell_max(grid: np.ndarray) -> np.ndarray:
    """(H - 1, W - 1) the highest of the four values bilinear interpolation reads in each cell, by brute force."""
    return np.max([grid[:-1, :-1], grid[1:, :-1], grid[:-1, 1:], grid[1:, 1:]], axis=0)


@pytest.mark.parametrize("shape", [(2, 2), (37, 23), (64, 65)])
def test_bound_covers_every_cell_of_the_range_and_is_exact_on_one_cell(shape):
    rng = np.random.default_rng(0)
    grid = rng.normal(size=shape).astype(np.float32)
    pyramid, cells = MaxPyramid(grid), _cell_max(grid)
    h, w = cells.shape
    ix0, iy0 = rng.integers(0, w, 500), rng.integers(0, h, 500)
    ix1 = np.minimum(ix0 + rng.integers(0, w, 500), w - 1)
    iy1 = np.minimum(iy0 + rng.integers(0, h, 500), h - 1)
    bound = pyramid.bound(ix0, iy0, ix1, iy1)
    exact = np.array([cells[a : b + 1, c : d + 1].max() for a, b, c, d in zip(iy0, iy1, ix0, ix1)])
    assert (bound >= exact).all()
    assert (bound <= grid.max()).all()
    np.testing.assert_array_equal(pyramid.bound(ix0, iy0, ix0, iy0), cells[iy0, ix0])


def test_a_grid_too_small_to_interpolate_is_refused():
    with pytest.raises(ValueError, match="at least 2 x 2"):
        MaxPyramid(np.zeros((1, 5), dtype=np.float32))


def test_skipping_clear_blocks_finds_the_same_hits(scene_factory, monkeypatch):
    """Camera-like rays over a real synthetic height field: the same distances, bit for bit, as sampling every
    distance of the schedule; and most ray blocks are skipped."""
    seq, _ = scene_factory("sunny", "daylight", seed=3)
    hf = seq.hf
    rng = np.random.default_rng(1)
    origin = np.array([0.0, 0.0, float(hf.height(0.0, 0.0)) + 1.6])
    az, el = rng.uniform(-np.pi, np.pi, 6000), rng.uniform(-0.5, 0.1, 6000)
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
    schedule = raycast.distance_schedule(0.3, 150.0, 0.12, 0.03)
    limit = np.full(len(dirs), 150.0)

    calls = []
    clear = raycast.clear_of_ground
    monkeypatch.setattr(raycast, "clear_of_ground", lambda *a, **k: calls.append(clear(*a, **k)) or calls[-1])
    skipping = raycast.march_terrain(origin, dirs, hf, limit, schedule)
    monkeypatch.setattr(raycast, "clear_of_ground", lambda hf, first, last, margin=0.0: np.zeros(len(first), bool))
    every = raycast.march_terrain(origin, dirs, hf, limit, schedule)

    np.testing.assert_array_equal(skipping, every)
    assert np.isfinite(every).mean() > 0.5  # most rays point at the ground
    assert np.concatenate(calls).mean() > 0.3  # and many of their blocks were skipped
