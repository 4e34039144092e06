"""Vectorised ray casting from one sensor origin against the height field and 3D primitives.

Primitives are boxes (yawed), vertical cylinders and (yawed) ellipsoids. A bounding-sphere test
for all rays x parts (one matrix product, since the rays share their origin) selects the pairs
that get the exact test; the terrain is ray-marched on a geometric schedule of distances with a
secant refinement at the first sign change. Blocks of the schedule whose segment stays above a max
pyramid of the height field (``height_bound``) are not sampled: the same hits from fewer height look-ups
(the mini world, `python -m wild_drive.synth preset=mini`, 2 workers, CPU with AMX: 349 s in a
fresh-clone `make demo` before, 214 s with it; every file byte for byte the same).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .terrain import HeightField

BOX, CYLINDER, ELLIPSOID = 0, 1, 2
# Refinements of a terrain crossing: too few leave a range-dependent bias that moves with the
# sensor (and makes scan registration underestimate motion).
REFINE_STEPS = 6


@dataclass
class Parts:
    kind: np.ndarray  # (P,) BOX / CYLINDER / ELLIPSOID
    centre: np.ndarray  # (P, 3) box / ellipsoid centre; cylinder base centre
    size: np.ndarray  # (P, 3) box half extents; cylinder (r, r, height); ellipsoid radii
    yaw: np.ndarray  # (P,)
    colour: np.ndarray  # (P, 3)
    reflectivity: np.ndarray  # (P,)
    obstacle: np.ndarray  # (P,) obstacle index

    def __len__(self) -> int:
        return len(self.kind)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding spheres: centres (P, 3), radii (P,)."""
        centre = self.centre.copy()
        cyl = self.kind == CYLINDER
        centre[cyl, 2] += self.size[cyl, 2] / 2
        radius = np.linalg.norm(self.size, axis=1)
        radius[cyl] = np.hypot(self.size[cyl, 0], self.size[cyl, 2] / 2)
        return centre, radius

    def select(self, mask: np.ndarray) -> "Parts":
        return Parts(
            *(getattr(self, f)[mask] for f in ("kind", "centre", "size", "yaw", "colour", "reflectivity", "obstacle"))
        )

    @staticmethod
    def concat(parts: list["Parts"]) -> "Parts":
        fields = ("kind", "centre", "size", "yaw", "colour", "reflectivity", "obstacle")
        if not parts:
            return Parts(
                np.zeros(0, int),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
                np.zeros(0),
                np.zeros((0, 3)),
                np.zeros(0),
                np.zeros(0, int),
            )
        return Parts(*(np.concatenate([getattr(p, f) for p in parts]) for f in fields))


@dataclass
class Hit:
    t: np.ndarray  # (N,) distance along the unit ray, inf where nothing was hit
    normal: np.ndarray  # (N, 3) world-frame unit normal
    part: np.ndarray  # (N,) part index, -1 for terrain or miss

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.t)


def _rot_z(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate (M, 3) vectors by -yaw about Z (world -> part-local)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def _unrot_z(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    return _rot_z(v, -yaw)


def _box(o, d, size):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1 = (-size - o) * inv
        t2 = (size - o) * inv
    tmin3 = np.minimum(t1, t2)
    tmax3 = np.maximum(t1, t2)
    tmin = tmin3.max(1)
    tmax = tmax3.min(1)
    ok = (tmax >= tmin) & (tmin > 1e-3)
    axis = tmin3.argmax(1)
    normal = np.zeros_like(o)
    rows = np.arange(len(o))
    normal[rows, axis] = -np.sign(d[rows, axis])
    return np.where(ok, tmin, np.inf), normal


def _cylinder(o, d, size):
    r, height = size[:, 0], size[:, 2]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1])
    c = o[:, 0] ** 2 + o[:, 1] ** 2 - r**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
    z_side = o[:, 2] + t_side * d[:, 2]
    side_ok = (disc >= 0) & (t_side > 1e-3) & (z_side >= 0) & (z_side <= height)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (height - o[:, 2]) / d[:, 2]
    p_top = o + t_top[:, None] * d
    top_ok = (t_top > 1e-3) & (p_top[:, 0] ** 2 + p_top[:, 1] ** 2 <= r**2) & (o[:, 2] > height)
    t = np.where(side_ok, t_side, np.inf)
    t = np.where(top_ok & (t_top < t), t_top, t)
    p = o + np.where(np.isfinite(t), t, 0)[:, None] * d
    normal = np.stack([p[:, 0], p[:, 1], np.zeros(len(p))], 1)
    normal[top_ok & (t == t_top)] = (0, 0, 1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
    return t, normal


def _ellipsoid(o, d, size):
    os_, ds_ = o / size, d / size
    a = (ds_**2).sum(1)
    b = 2 * (os_ * ds_).sum(1)
    c = (os_**2).sum(1) - 1
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    ok = (disc >= 0) & (t > 1e-3)
    t = np.where(ok, t, np.inf)
    p = o + np.where(ok, t, 0)[:, None] * d
    normal = p / size**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
    return t, normal


_EXACT = {BOX: _box, CYLINDER: _cylinder, ELLIPSOID: _ellipsoid}


def candidate_pairs(origin: np.ndarray, dirs: np.ndarray, parts: Parts, t_max: float) -> tuple[np.ndarray, np.ndarray]:
    """(ray, part) index pairs whose ray meets the part's bounding sphere.

    Rays are sorted by azimuth once; each part only tests the rays inside its azimuth interval
    (a searchsorted range), so the cost grows with the pairs, not with rays x parts.
    """
    centre_b, radius_b = parts.bounds()
    oc = centre_b - origin  # (P, 3)
    dist_xy = np.hypot(oc[:, 0], oc[:, 1])
    near = np.flatnonzero(np.linalg.norm(oc, axis=1) - radius_b < t_max)
    az = np.arctan2(dirs[:, 1], dirs[:, 0])
    order = np.argsort(az)
    az_sorted = az[order]
    rays, pids = [], []
    for p in near:
        if dist_xy[p] <= radius_b[p]:
            cand = np.arange(len(dirs))
        else:
            centre_az = np.arctan2(oc[p, 1], oc[p, 0])
            half = np.arcsin(radius_b[p] / dist_xy[p]) + 1e-3
            lo, hi = centre_az - half, centre_az + half
            pieces = []
            for a, b in ((lo, hi), (lo + 2 * np.pi, hi + 2 * np.pi), (lo - 2 * np.pi, hi - 2 * np.pi)):
                i0, i1 = np.searchsorted(az_sorted, [a, b])
                if i1 > i0:
                    pieces.append(order[i0:i1])
            if not pieces:
                continue
            cand = np.concatenate(pieces)
        tca = dirs[cand] @ oc[p]
        d2 = oc[p] @ oc[p] - tca**2
        ok = (d2 <= radius_b[p] ** 2) & (tca + radius_b[p] > 0)
        rays.append(cand[ok])
        pids.append(np.full(int(ok.sum()), p))
    if not rays:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(rays), np.concatenate(pids)


def cast_parts(origin: np.ndarray, dirs: np.ndarray, parts: Parts, t_max: float) -> Hit:
    n = len(dirs)
    t_best = np.full(n, np.inf)
    normal_best = np.zeros((n, 3))
    part_best = np.full(n, -1)
    if len(parts) == 0:
        return Hit(t_best, normal_best, part_best)
    ray, pid = candidate_pairs(origin, dirs, parts, t_max)
    if len(ray) == 0:
        return Hit(t_best, normal_best, part_best)
    t_pair = np.full(len(ray), np.inf)
    n_pair = np.zeros((len(ray), 3))
    for kind, fn in _EXACT.items():
        sel = parts.kind[pid] == kind
        if not sel.any():
            continue
        p = pid[sel]
        o_local = _rot_z(origin[None, :] - parts.centre[p], parts.yaw[p])
        d_local = _rot_z(dirs[ray[sel]], parts.yaw[p])
        t, nrm = fn(o_local, d_local, parts.size[p])
        t_pair[sel] = t
        n_pair[sel] = _unrot_z(nrm, parts.yaw[p])
    keep = t_pair < t_max
    ray, pid, t_pair, n_pair = ray[keep], pid[keep], t_pair[keep], n_pair[keep]
    order = np.lexsort((t_pair, ray))
    ray, pid, t_pair, n_pair = ray[order], pid[order], t_pair[order], n_pair[order]
    first = np.unique(ray, return_index=True)[1]
    r = ray[first]
    t_best[r] = t_pair[first]
    normal_best[r] = n_pair[first]
    part_best[r] = pid[first]
    return Hit(t_best, normal_best, part_best)


def distance_schedule(t_min: float, t_max: float, min_step: float, rel_step: float) -> np.ndarray:
    ts = [t_min]
    while ts[-1] < t_max:
        ts.append(ts[-1] + max(min_step, rel_step * ts[-1]))
    return np.array(ts)


def clear_of_ground(hf: HeightField, first: np.ndarray, last: np.ndarray, margin: float = 1e-3) -> np.ndarray:
    """(N,) whether the straight segments ``first`` -> ``last`` (N, 3) stay above the rough surface everywhere.

    Conservative: the segment's lower end against the highest surface point of the cells its footprint covers
    (one cell of slack around it, ``margin`` metres for float rounding); False means "perhaps not"."""
    fx0, fy0 = hf.grid_coords(first[:, 0], first[:, 1])
    fx1, fy1 = hf.grid_coords(last[:, 0], last[:, 1])
    cells_y, cells_x = hf.rough.shape[0] - 2, hf.rough.shape[1] - 2  # the last interpolation cell
    ix0 = np.clip(np.minimum(fx0, fx1).astype(np.int64) - 1, 0, cells_x)
    ix1 = np.clip(np.maximum(fx0, fx1).astype(np.int64) + 1, 0, cells_x)
    iy0 = np.clip(np.minimum(fy0, fy1).astype(np.int64) - 1, 0, cells_y)
    iy1 = np.clip(np.maximum(fy0, fy1).astype(np.int64) + 1, 0, cells_y)
    return np.minimum(first[:, 2], last[:, 2]) - margin > hf.rough_bound.bound(ix0, iy0, ix1, iy1)


def march_terrain(
    origin: np.ndarray, dirs: np.ndarray, hf: HeightField, t_limit: np.ndarray, schedule: np.ndarray, block: int = 12
) -> np.ndarray:
    """(N,) distance to the first terrain crossing before t_limit (inf where none).

    The distances of ``schedule`` are sampled in blocks of ``block``; a ray whose segment over a block stays above
    the ground (:func:`clear_of_ground`) is evaluated at the block's last distance only, which finds the crossings
    that sampling every distance finds, from the same samples."""
    n = len(dirs)
    t_hit = np.full(n, np.inf)
    zmax = hf.zmax + 0.05
    origin = origin.astype(np.float32)
    dirs = dirs.astype(np.float32)
    schedule = schedule.astype(np.float32)
    # A ray that starts above every hill and points up never meets the ground.
    active = np.flatnonzero(~((dirs[:, 2] >= 0) & (origin[2] > zmax)))
    prev_t = np.full(len(active), schedule[0])
    p0 = origin + schedule[0] * dirs[active]
    prev_f = p0[:, 2] - hf.height(p0[:, 0], p0[:, 1])
    for start in range(1, len(schedule), block):
        if len(active) == 0:
            break
        ts = schedule[start : start + block]  # (B,)
        d = dirs[active]
        last = origin + ts[-1] * d  # (Na, 3)
        f_last = np.empty(len(active), dtype=prev_f.dtype)
        crossed = np.zeros(len(active), dtype=bool)
        clear = clear_of_ground(hf, origin + ts[0] * d, last)
        f_last[clear] = last[clear, 2] - hf.height(last[clear, 0], last[clear, 1])
        near = np.flatnonzero(~clear)  # rays that may cross in this block
        if len(near):
            dn = d[near]
            pts = origin + ts[None, :, None] * dn[:, None, :]  # (Nn, B, 3)
            f = pts[..., 2] - hf.height(pts[..., 0], pts[..., 1])  # (Nn, B)
            f_last[near] = f[:, -1]
            f_all = np.concatenate([prev_f[near, None], f], axis=1)
            t_all = np.concatenate([prev_t[near, None], np.broadcast_to(ts, f.shape)], axis=1)
            below = f_all[:, 1:] < 0
            crossed[near] = below.any(1)
            k = below.argmax(1)
            rows = np.flatnonzero(crossed[near])
            if len(rows):
                kk = k[rows]
                fa, fb = f_all[rows, kk], f_all[rows, kk + 1]
                ta, tb = t_all[rows, kk], t_all[rows, kk + 1]
                for _ in range(REFINE_STEPS):  # regula falsi on the bracketing interval
                    tm = ta + (tb - ta) * fa / np.maximum(fa - fb, 1e-9)
                    pm = origin + tm[:, None] * dn[rows]
                    fm = pm[:, 2] - hf.height(pm[:, 0], pm[:, 1])
                    above = fm > 0
                    ta, fa = np.where(above, tm, ta), np.where(above, fm, fa)
                    tb, fb = np.where(above, tb, tm), np.where(above, fb, fm)
                t_hit[active[near[rows]]] = ta + (tb - ta) * fa / np.maximum(fa - fb, 1e-9)
        alive = ~crossed & (ts[-1] < t_limit[active]) & ~((d[:, 2] >= 0) & (last[:, 2] > zmax))
        active, prev_t, prev_f = active[alive], np.full(alive.sum(), ts[-1]), f_last[alive]
    t_hit[t_hit > t_limit] = np.inf
    return t_hit.astype(np.float64)


def cast(
    origin: np.ndarray, dirs: np.ndarray, hf: HeightField, parts: Parts, t_max: float, schedule: np.ndarray
) -> Hit:
    """First hit of each unit ray (N, 3) from ``origin`` against the parts, then the terrain."""
    hit = cast_parts(origin, dirs, parts, t_max)
    t_ter = march_terrain(origin, dirs, hf, np.minimum(hit.t, t_max), schedule)
    terrain = t_ter < hit.t
    if terrain.any():
        p = origin + t_ter[terrain, None] * dirs[terrain]
        hit.normal[terrain] = hf.normal(p[:, 0], p[:, 1])
        hit.t[terrain] = t_ter[terrain]
        hit.part[terrain] = -1
    return hit
