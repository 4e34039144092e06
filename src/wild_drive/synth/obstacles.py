"""Obstacles as groups of 3D primitives, and their placement on and beside the track.

Classes (the OR-C2P obstacle vocabulary): vehicle, pedestrian, animal, rock, tree, pole, building,
unknown (clutter: crates, barrels, barriers). Roles: ``background`` (tree lines, power poles,
farm buildings well off the track), ``beside`` (within 3 m of the track edge: labelled, does not
block), ``partial`` (occupies one side of the track: the vehicle swerves), ``block`` (spans the
track: the vehicle stops).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .raycast import BOX, CYLINDER, ELLIPSOID, Parts
from .terrain import HeightField, Track

OBSTACLE_CLASSES = ("vehicle", "pedestrian", "animal", "rock", "tree", "pole", "building", "unknown")


@dataclass
class Obstacle:
    index: int
    cls: str
    role: str
    xy: np.ndarray  # (2,) world centre
    s: float  # track coordinates of the centre
    d: float
    radius: float  # xy footprint radius
    height: float
    footprint: np.ndarray  # (K, 5) per part: s_min, s_max, d_min, d_max (track coordinates), bottom above ground

    def low_footprint(self, clearance: float = 2.0) -> np.ndarray:
        """(K', 4) extents of the parts a vehicle cannot pass under (tree crowns are left out)."""
        return self.footprint[self.footprint[:, 4] < clearance, :4]


class _PartList:
    def __init__(self):
        self.rows: list[tuple] = []

    def add(self, kind, centre, size, yaw, colour, reflectivity):
        self.rows.append(
            (
                kind,
                np.asarray(centre, float),
                np.asarray(size, float),
                float(yaw),
                np.asarray(colour, float),
                float(reflectivity),
            )
        )

    def parts(self, obstacle: int) -> Parts:
        k = len(self.rows)
        return Parts(
            kind=np.array([r[0] for r in self.rows]),
            centre=np.array([r[1] for r in self.rows]).reshape(k, 3),
            size=np.array([r[2] for r in self.rows]).reshape(k, 3),
            yaw=np.array([r[3] for r in self.rows]),
            colour=np.array([r[4] for r in self.rows]).reshape(k, 3),
            reflectivity=np.array([r[5] for r in self.rows]),
            obstacle=np.full(k, obstacle),
        )


def _local(base, yaw, dx, dy, z):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([base[0] + c * dx - s * dy, base[1] + s * dx + c * dy, base[2] + z])


# Builders: (parts, rng, base xyz on the ground, yaw, block) -> None. ``yaw`` points the object's
# long axis; ``block`` asks for a version wide enough to span the track.
Builder = Callable[[_PartList, np.random.Generator, np.ndarray, float, bool], None]
BUILDERS: dict[str, Builder] = {}


def builder(name: str):
    def deco(fn: Builder) -> Builder:
        BUILDERS[name] = fn
        return fn

    return deco


@builder("vehicle")
def _vehicle(pl, rng, base, yaw, block):
    colour = [(0.75, 0.1, 0.08), (0.1, 0.2, 0.6), (0.9, 0.9, 0.9), (0.15, 0.15, 0.15), (0.2, 0.45, 0.2)][
        rng.integers(5)
    ]
    length, width, height = (7.0, 2.5, 2.0) if block else (rng.uniform(4.0, 5.0), 1.85, 1.0)
    pl.add(BOX, _local(base, yaw, 0, 0, 0.35 + height / 2), (length / 2, width / 2, height / 2), yaw, colour, 0.7)
    pl.add(
        BOX,
        _local(base, yaw, -0.3 * length / 2, 0, 0.35 + height + 0.3),
        (length * 0.3, width / 2 * 0.95, 0.3),
        yaw,
        np.array(colour) * 0.6 + 0.1,
        0.5,
    )


@builder("pedestrian")
def _pedestrian(pl, rng, base, yaw, block):
    offsets = np.linspace(-3.2, 3.2, 6) if block else [0.0]
    for dy in offsets:
        h = rng.uniform(1.4, 1.55)
        colour = rng.uniform(0.1, 0.8, 3)
        pl.add(CYLINDER, _local(base, yaw, 0, dy, 0), (0.22, 0.22, h), 0, colour, 0.45)
        pl.add(ELLIPSOID, _local(base, yaw, 0, dy, h + 0.13), (0.12, 0.12, 0.14), 0, (0.8, 0.62, 0.5), 0.4)


@builder("animal")
def _animal(pl, rng, base, yaw, block):
    offsets = np.linspace(-3.0, 3.0, 4) if block else [0.0]
    for dy in offsets:
        k = rng.uniform(0.6, 1.1)
        colour = [(0.4, 0.25, 0.12), (0.85, 0.82, 0.75), (0.1, 0.08, 0.06)][rng.integers(3)]
        leg = 0.75 * k
        pl.add(ELLIPSOID, _local(base, yaw, 0, dy, leg + 0.3 * k), (0.8 * k, 0.3 * k, 0.35 * k), yaw, colour, 0.35)
        pl.add(
            ELLIPSOID, _local(base, yaw, 0.85 * k, dy, leg + 0.6 * k), (0.25 * k, 0.14 * k, 0.16 * k), yaw, colour, 0.35
        )
        for lx in (-0.5, 0.5):
            for ly in (-0.15, 0.15):
                pl.add(
                    CYLINDER, _local(base, yaw, lx * k, dy + ly * k, 0), (0.06 * k, 0.06 * k, leg + 0.1), 0, colour, 0.3
                )


@builder("rock")
def _rock(pl, rng, base, yaw, block):
    offsets = np.linspace(-3.4, 3.4, 4) if block else [0.0]
    for dy in offsets:
        r = rng.uniform(0.9, 1.3) if block else rng.uniform(0.4, 1.1)
        radii = (r * rng.uniform(0.9, 1.3), r, r * rng.uniform(0.5, 0.8))
        g = rng.uniform(0.35, 0.55)
        pl.add(
            ELLIPSOID,
            _local(base, yaw, 0, dy, radii[2] * 0.5),
            radii,
            yaw + rng.uniform(0, 3),
            (g, g * 0.97, g * 0.92),
            0.4,
        )


@builder("tree")
def _tree(pl, rng, base, yaw, block):
    green = np.array([rng.uniform(0.12, 0.25), rng.uniform(0.3, 0.45), rng.uniform(0.08, 0.18)])
    if block:  # a fallen trunk across the track, its crown at one end
        pl.add(BOX, _local(base, yaw, 0, 0, 0.35), (0.35, 4.2, 0.35), yaw, (0.35, 0.25, 0.15), 0.3)
        pl.add(ELLIPSOID, _local(base, yaw, 0, 4.5, 1.2), (1.6, 1.8, 1.3), yaw, green, 0.6)
        return
    h = rng.uniform(3.5, 7.0)
    r = rng.uniform(0.12, 0.3)
    pl.add(CYLINDER, _local(base, yaw, 0, 0, 0), (r, r, h), 0, (0.33, 0.24, 0.16), 0.3)
    crown = rng.uniform(1.3, 2.6)
    pl.add(
        ELLIPSOID,
        _local(base, yaw, 0, 0, h + crown * 0.4),
        (crown, crown, crown * rng.uniform(1.0, 1.5)),
        0,
        green,
        0.6,
    )


@builder("pole")
def _pole(pl, rng, base, yaw, block):
    h = rng.uniform(5.0, 8.0)
    r = rng.uniform(0.1, 0.15)
    pl.add(CYLINDER, base, (r, r, h), 0, [(0.55, 0.55, 0.55), (0.42, 0.32, 0.2)][rng.integers(2)], 0.55)


@builder("building")
def _building(pl, rng, base, yaw, block):
    lx, ly, h = rng.uniform(4, 10), rng.uniform(4, 8), rng.uniform(2.8, 5.5)
    wall = [(0.85, 0.8, 0.7), (0.75, 0.42, 0.32), (0.9, 0.9, 0.88), (0.55, 0.55, 0.58)][rng.integers(4)]
    pl.add(BOX, _local(base, yaw, 0, 0, h / 2), (lx / 2, ly / 2, h / 2), yaw, wall, 0.6)
    pl.add(BOX, _local(base, yaw, 0, 0, h + 0.3), (lx / 2 + 0.3, ly / 2 + 0.3, 0.3), yaw, (0.45, 0.2, 0.15), 0.4)


@builder("unknown")
def _unknown(pl, rng, base, yaw, block):
    if block:  # a barrier
        pl.add(BOX, _local(base, yaw, 0, 0, 0.6), (0.25, 3.6, 0.6), yaw, (0.9, 0.5, 0.1), 0.8)
        return
    colour = rng.uniform(0.1, 0.95, 3)
    if rng.random() < 0.5:
        size = rng.uniform(0.3, 0.8, 3)
        pl.add(BOX, _local(base, yaw, 0, 0, size[2]), size, yaw + rng.uniform(0, 1), colour, 0.6)
    else:
        r = rng.uniform(0.3, 0.45)
        pl.add(CYLINDER, base, (r, r, rng.uniform(0.8, 1.1)), 0, colour, 0.7)


def _footprint(parts: Parts, track: Track) -> np.ndarray:
    """(K, 4) s/d extents of each part, from its xy bounding circle and the nearest centreline point."""
    centre, radius = parts.bounds()
    xy = centre[:, :2]
    d2 = ((track.xy[None, :, :] - xy[:, None, :]) ** 2).sum(-1)
    i = d2.argmin(1)
    h = track.heading[i]
    rel = xy - track.xy[i]
    d = -np.sin(h) * rel[:, 0] + np.cos(h) * rel[:, 1]
    r_xy = np.where(
        parts.kind == BOX, np.hypot(parts.size[:, 0], parts.size[:, 1]), np.maximum(parts.size[:, 0], parts.size[:, 1])
    )
    r_xy = np.minimum(r_xy, radius)
    # A box across the track: its long axis' extent along the normal, not its circle.
    s = track.s[i]
    out = np.stack([s - r_xy, s + r_xy, d - r_xy, d + r_xy], 1)
    box = parts.kind == BOX
    if box.any():
        rel_yaw = parts.yaw[box] - h[box]
        ext_d = np.abs(np.sin(rel_yaw)) * parts.size[box, 0] + np.abs(np.cos(rel_yaw)) * parts.size[box, 1]
        ext_s = np.abs(np.cos(rel_yaw)) * parts.size[box, 0] + np.abs(np.sin(rel_yaw)) * parts.size[box, 1]
        out[box] = np.stack([s[box] - ext_s, s[box] + ext_s, d[box] - ext_d, d[box] + ext_d], 1)
    return out


def place(
    obstacles: list[Obstacle],
    parts: list[Parts],
    cls: str,
    role: str,
    s: float,
    d: float,
    yaw_rel: float,
    track: Track,
    hf: HeightField,
    rng: np.random.Generator,
    block: bool = False,
) -> None:
    xy = track.point(s, d)
    heading = float(track.heading_at(s))
    base = np.array([xy[0], xy[1], float(hf.height(xy[0], xy[1], smooth=True)) - 0.05])
    pl = _PartList()
    BUILDERS[cls](pl, rng, base, heading + yaw_rel, block)
    index = len(obstacles)
    p = pl.parts(index)
    bottom = np.where(p.kind == CYLINDER, p.centre[:, 2], p.centre[:, 2] - p.size[:, 2]) - base[2]
    fp = np.concatenate([_footprint(p, track), bottom[:, None]], axis=1)
    top = float((p.centre[:, 2] + p.size[:, 2]).max() - base[2])
    obstacles.append(
        Obstacle(
            index,
            cls,
            role,
            xy,
            float(s),
            float(d),
            float(max(fp[:, 3].max() - fp[:, 2].min(), fp[:, 1].max() - fp[:, 0].min()) / 2),
            top,
            fp,
        )
    )
    parts.append(p)


def populate(
    track: Track,
    hf: HeightField,
    rng: np.random.Generator,
    *,
    events: list[tuple[float, str, str]],
    tree_spacing_m: float,
    pole_line: bool,
    buildings: int,
    block: tuple[float, str] | None,
    end_s: float,
    beside_offset_m: tuple[float, float] = (0.3, 1.8),
    partial_inset_m: tuple[float, float] = (0.2, 0.9),
    block_offset_m: tuple[float, float] = (0.0, 0.4),
) -> tuple[list[Obstacle], Parts]:
    """Place the events (s, role, class), an optional track block, and the background.

    A ``partial`` obstacle's centre stands ``partial_inset_m`` inside a track edge; a ``beside`` one's
    ``beside_offset_m`` beyond the edge plus its clearance (0.6 m, a building 3 m); a block's
    ``block_offset_m`` to either side of the centreline (the free space of a blocked track is the other side).
    """
    half = track.width / 2
    obstacles: list[Obstacle] = []
    parts: list[Parts] = []
    taken: list[float] = []
    for s, role, cls in events:
        side = rng.choice([-1.0, 1.0])
        if role == "partial":
            d = side * (half - rng.uniform(*partial_inset_m))
            yaw = 0.0 if cls == "vehicle" else rng.uniform(0, np.pi)
        else:
            extra = 3.0 if cls == "building" else 0.6
            d = side * (half + extra + rng.uniform(*beside_offset_m))
            yaw = rng.uniform(-0.3, 0.3) if cls in ("vehicle", "building") else rng.uniform(0, np.pi)
        place(obstacles, parts, cls, role, s, d, yaw, track, hf, rng)
        taken.append(s)
    if block is not None:
        s_b, cls = block
        yaw = np.pi / 2 if cls == "vehicle" else 0.0
        lo, hi = block_offset_m
        v = rng.uniform(-hi, hi)  # side and size of the offset; with lo = 0 exactly this draw, as before the option
        d_b = np.sign(v) * (lo + abs(v) * (hi - lo) / hi) if hi > 0 else 0.0
        place(obstacles, parts, cls, "block", s_b, float(d_b), yaw, track, hf, rng, block=True)
        taken.append(s_b)
    taken_arr = np.array(taken + [-1e9])
    for side in (-1.0, 1.0):
        s = rng.uniform(0, tree_spacing_m)
        while s < end_s:
            d = side * (half + rng.uniform(5.0, 26.0))
            if np.abs(taken_arr - s).min() > 6:
                place(obstacles, parts, "tree", "background", s, d, 0.0, track, hf, rng)
            s += rng.uniform(0.5, 1.5) * tree_spacing_m
    if pole_line:
        side = rng.choice([-1.0, 1.0])
        for s in np.arange(rng.uniform(5, 30), end_s, 35.0):
            place(obstacles, parts, "pole", "background", s, side * (half + rng.uniform(4.5, 6.0)), 0.0, track, hf, rng)
    for _ in range(buildings):
        s = rng.uniform(10, end_s)
        place(
            obstacles,
            parts,
            "building",
            "background",
            s,
            rng.choice([-1.0, 1.0]) * (half + rng.uniform(10, 22)),
            rng.uniform(-0.3, 0.3),
            track,
            hf,
            rng,
        )
    return obstacles, Parts.concat(parts)
