"""Terrain: a winding track (centreline, width, material segments) carved into a height field.

World frame: X east, Y north, Z up, metres; the track starts at the origin heading +Y. Grid cells
hold a smooth height (hills + the carved track; used for the vehicle's attitude), a rough height
(smooth + per-material roughness; what the sensors see) and a material id.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .height_bound import MaxPyramid
from .materials import MATERIAL_INDEX, MATERIALS, difficulty_of

SENSOR_HEIGHT_M = 1.7  # vehicle-frame origin (the LiDAR) above the ground, as measured on ORFD


@dataclass
class Segment:
    s0: float
    s1: float
    material: str
    difficulty: str
    severity: int = 0  # 1 raises the material's base difficulty: rougher and darker


@dataclass
class Track:
    s: np.ndarray  # (S,) arc length, metres, spacing ds
    xy: np.ndarray  # (S, 2) centreline
    heading: np.ndarray  # (S,) direction of travel, radians from +X
    width: float
    segments: list[Segment]
    ds: float

    def index(self, s: np.ndarray | float) -> np.ndarray:
        return np.clip(np.round(np.asarray(s) / self.ds).astype(int), 0, len(self.s) - 1)

    def heading_at(self, s) -> np.ndarray:
        return np.interp(s, self.s, self.heading)

    def point(self, s, d=0.0) -> np.ndarray:
        """(…, 2) world xy at arc length s and lateral offset d (positive = left), interpolated."""
        s = np.asarray(s, dtype=float)
        h = self.heading_at(s)
        centre = np.stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])], axis=-1)
        normal = np.stack([-np.sin(h), np.cos(h)], axis=-1)
        return centre + np.asarray(d, dtype=float)[..., None] * normal

    def segment_at(self, s: float) -> Segment:
        for seg in self.segments:
            if seg.s0 <= s < seg.s1:
                return seg
        return self.segments[-1]


def _smooth_noise(n: int, rng: np.random.Generator, corr: int) -> np.ndarray:
    """(n,) zero-mean unit-ish noise correlated over ~corr samples."""
    from scipy.ndimage import gaussian_filter1d

    x = gaussian_filter1d(rng.standard_normal(n + 4 * corr), corr, mode="wrap")[2 * corr : 2 * corr + n]
    return x / (x.std() + 1e-9)


def make_track(
    length_m: float,
    rng: np.random.Generator,
    *,
    width: float,
    max_curvature: float,
    track_materials: dict[str, float],
    segment_m: tuple[float, float],
    severity_p: float,
    ds: float = 0.5,
) -> Track:
    n = int(length_m / ds) + 1
    s = np.arange(n) * ds
    curvature = np.clip(_smooth_noise(n, rng, int(25 / ds)) * max_curvature * 0.55, -max_curvature, max_curvature)
    curvature[: int(15 / ds)] *= np.linspace(0, 1, int(15 / ds))  # start straight
    heading = np.pi / 2 + np.cumsum(curvature) * ds
    heading -= heading[0] - np.pi / 2
    xy = np.zeros((n, 2))
    xy[1:] = np.cumsum(np.stack([np.cos(heading[:-1]), np.sin(heading[:-1])], 1) * ds, axis=0)
    names = list(track_materials)
    probs = np.array([track_materials[k] for k in names], dtype=float)
    probs /= probs.sum()
    segments, s0, prev = [], 0.0, None
    while s0 < length_m:
        length = rng.uniform(*segment_m)
        material = rng.choice(names, p=probs)
        if material == prev and len(names) > 1:
            material = rng.choice(names, p=probs)
        severity = int(rng.random() < severity_p)
        segments.append(Segment(s0, s0 + length, str(material), difficulty_of(str(material), severity), severity))
        prev, s0 = material, s0 + length
    return Track(s=s, xy=xy, heading=heading, width=width, segments=segments, ds=ds)


@dataclass
class HeightField:
    x0: float
    y0: float
    res: float
    smooth: np.ndarray  # (H, W) metres, rows = y
    rough: np.ndarray  # (H, W)
    material: np.ndarray  # (H, W) int8 material id
    track_s: np.ndarray  # (H, W) float32 arc length of the nearest centreline point
    track_d: np.ndarray  # (H, W) float32 signed lateral offset (left positive)
    severity: np.ndarray  # (H, W) float32 0..2 (impassable patches 2): roughness / darkening

    @property
    def zmax(self) -> float:
        return float(self.rough.max())

    def _cell(self, x, y):
        fx = (np.asarray(x) - self.x0) / self.res
        fy = (np.asarray(y) - self.y0) / self.res
        return fx, fy

    def height(self, x, y, smooth: bool = False) -> np.ndarray:
        """Bilinear height at world (x, y); outside the grid the edge value continues.

        The grid coordinates are in the dtype of ``x`` (float32 in the ray marcher); the interpolation weights, and
        so the result, are float64 (the int32 cell indices promote them)."""
        grid = self.smooth if smooth else self.rough
        w = grid.shape[1]
        x = np.asarray(x)
        fx, fy = self.grid_coords(x, y)
        ix = fx.astype(np.int32)
        iy = fy.astype(np.int32)
        ax = fx - ix
        ay = fy - iy
        flat = grid.ravel()
        idx = iy * w + ix
        top = flat[idx]
        top += (flat[idx + 1] - top) * ax
        bottom = flat[idx + w]
        bottom += (flat[idx + w + 1] - bottom) * ax
        out = top + (bottom - top) * ay
        return out.reshape(x.shape) if x.ndim else out[0]

    def grid_coords(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(fx, fy) fractional grid coordinates of world (x, y), at least 1-D, clipped into the grid as
        :meth:`height` reads it (so ``int(fx)`` is the interpolation cell); in the dtype of ``x`` (float32 or float64)."""
        x = np.asarray(x)
        h, w = self.rough.shape
        dt = np.float32 if x.dtype == np.float32 else np.float64
        fx = np.atleast_1d((x.astype(dt) - dt(self.x0)) * dt(1 / self.res))
        fy = np.atleast_1d((np.asarray(y, dtype=dt) - dt(self.y0)) * dt(1 / self.res))
        np.clip(fx, 0, w - 1.001, out=fx)
        np.clip(fy, 0, h - 1.001, out=fy)
        return fx, fy

    @cached_property
    def rough_bound(self) -> MaxPyramid:
        """Upper bounds of the rough surface over cell ranges (the ray marcher's skip test)."""
        return MaxPyramid(self.rough)

    def lookup(self, name: str, x, y) -> np.ndarray:
        grid = getattr(self, name)
        fx, fy = self._cell(x, y)
        h, w = grid.shape
        ix = np.clip(np.round(fx).astype(np.int32), 0, w - 1)
        iy = np.clip(np.round(fy).astype(np.int32), 0, h - 1)
        return grid[iy, ix]

    def normal(self, x, y) -> np.ndarray:
        """(…, 3) unit surface normal of the rough surface."""
        e = self.res
        dzdx = (self.height(x + e, y) - self.height(x - e, y)) / (2 * e)
        dzdy = (self.height(x, y + e) - self.height(x, y - e)) / (2 * e)
        n = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _hills(X: np.ndarray, Y: np.ndarray, rng: np.random.Generator, amplitude: float) -> np.ndarray:
    z = np.zeros_like(X)
    for _ in range(6):
        wavelength = rng.uniform(35, 160)
        angle = rng.uniform(0, np.pi)
        phase = rng.uniform(0, 2 * np.pi)
        k = 2 * np.pi / wavelength
        z += rng.uniform(0.3, 1.0) * np.sin(k * (np.cos(angle) * X + np.sin(angle) * Y) + phase)
    return amplitude * z / 3.0


def make_heightfield(
    track: Track,
    rng: np.random.Generator,
    *,
    margin_m: float,
    res: float,
    hill_amplitude: float,
    ground_materials: dict[str, float],
    impassable_from: float | None = None,
    impassable_material: str = "mud",
    relief_m: tuple[float, float] = (0.05, 0.30),
) -> HeightField:
    from scipy.ndimage import gaussian_filter, gaussian_filter1d
    from scipy.spatial import cKDTree

    lo = track.xy.min(0) - margin_m
    hi = track.xy.max(0) + margin_m
    xs = np.arange(lo[0], hi[0], res)
    ys = np.arange(lo[1], hi[1], res)
    X, Y = np.meshgrid(xs, ys)  # (H, W)
    hills = _hills(X, Y, rng, hill_amplitude)
    hills -= np.interp(0, xs, hills[np.argmin(np.abs(ys))])  # ~0 at the start

    dist, idx = cKDTree(track.xy).query(np.stack([X.ravel(), Y.ravel()], 1), workers=1)
    idx = idx.reshape(X.shape)
    h = track.heading[idx]
    rel_x = X - track.xy[idx, 0]
    rel_y = Y - track.xy[idx, 1]
    d = -np.sin(h) * rel_x + np.cos(h) * rel_y  # signed lateral, left positive
    s = track.s[idx]

    # Track profile: the hills along the centreline, smoothed along s, slightly sunk into the ground.
    ix = np.clip(((track.xy[:, 0] - lo[0]) / res).astype(int), 0, len(xs) - 1)
    iy = np.clip(((track.xy[:, 1] - lo[1]) / res).astype(int), 0, len(ys) - 1)
    centre_h = gaussian_filter1d(hills[iy, ix], 20 / track.ds, mode="nearest") - 0.08
    half = track.width / 2
    blend = np.clip((np.abs(d) - half - 0.3) / 4.0, 0, 1)
    blend = blend * blend * (3 - 2 * blend)
    berm = 0.12 * np.exp(-((np.abs(d) - half - 0.6) ** 2) / 0.3)
    smooth = centre_h[idx] * (1 - blend) + hills * blend + berm

    # Materials: ground mix off the track, segments on it (edge frayed by noise).
    names = list(ground_materials)
    probs = np.array([ground_materials[k] for k in names], float)
    probs /= probs.sum()
    patch = gaussian_filter(rng.standard_normal(X.shape), 6 / res)
    patch = (patch - patch.min()) / (np.ptp(patch) + 1e-9)
    cuts = np.cumsum(probs)[:-1]
    ground = np.array([MATERIAL_INDEX[n] for n in names], np.int8)[np.searchsorted(cuts, patch)]
    seg_start = np.array([seg.s0 for seg in track.segments])
    seg_mat = np.array([MATERIAL_INDEX[seg.material] for seg in track.segments], np.int8)
    seg_sev = np.array([seg.severity for seg in track.segments], float)
    seg_id = np.clip(np.searchsorted(seg_start, s, side="right") - 1, 0, len(track.segments) - 1)
    fray = gaussian_filter(rng.standard_normal(X.shape), 0.6 / res) * 1.5
    on_track = np.abs(d) < half + 0.25 * fray
    material = np.where(on_track, seg_mat[seg_id], ground)
    severity = np.where(on_track, seg_sev[seg_id], 0.0)
    if impassable_from is not None:
        patch_area = on_track | (np.abs(d) < half + 3)
        imp = patch_area & (s >= impassable_from)
        material = np.where(imp, MATERIAL_INDEX[impassable_material], material)
        severity = np.where(imp, 2.0, severity)

    rough_std = np.array([m.roughness for m in MATERIALS])[material] * (1 + 1.2 * severity)
    noise = gaussian_filter(rng.standard_normal(X.shape), 0.5)
    noise /= noise.std() + 1e-9
    # Mid-scale relief (clumps, hummocks, potholes; 1-3 m): breaks the LiDAR rings on the ground
    # so scan registration is not ring-locked, stronger off the track than on it.
    relief = gaussian_filter(rng.standard_normal(X.shape), 0.5 / res)
    relief *= np.where(on_track, relief_m[0], relief_m[1]) / (relief.std() + 1e-9)
    rough = smooth + rough_std * noise + relief
    if impassable_from is not None:  # deep ruts and puddles: a dip the sensors can see
        rough = np.where(severity >= 2, rough - 0.25 + 0.15 * np.sin(d * 2.5), rough)
    return HeightField(
        x0=float(xs[0]),
        y0=float(ys[0]),
        res=res,
        smooth=smooth.astype(np.float32),
        rough=rough.astype(np.float32),
        material=material.astype(np.int8),
        track_s=s.astype(np.float32),
        track_d=d.astype(np.float32),
        severity=severity.astype(np.float32),
    )
