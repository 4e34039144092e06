"""Pinhole camera render: one ray per pixel cast against terrain and primitives, shaded by the
illumination, hazed / fogged by depth, then rain streaks or snow flakes and sensor noise.

Returns the image together with the per-pixel z-depth, obstacle index and surface class (ground truth
for tests, ``dense_depth`` and ``gt_image``: road is the track's surface that no obstacle hides and
that is not impassable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wild_drive.data.orad3d.calib import Calibration

from . import materials
from .raycast import Parts, cast, distance_schedule
from .terrain import HeightField
from .weather import CAMERA_WEATHER, ILLUMINATION

MAX_DEPTH_M = 220.0


@dataclass
class CameraFrame:
    image: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 camera z in metres, 0 where sky
    obstacle: np.ndarray  # (H, W) int32 obstacle index, -1 for terrain / sky
    surface: np.ndarray  # (H, W) uint8 road / non-road / sky (``wild_drive.data.orad3d.freespace`` classes)


def hash_noise(ix: np.ndarray, iy: np.ndarray, seed: int = 0) -> np.ndarray:
    """Deterministic value noise in [-1, 1] per integer cell (world-anchored texture)."""
    h = (ix.astype(np.int64) * 73856093) ^ (iy.astype(np.int64) * 19349663) ^ (seed * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF).astype(np.float64) / 32767.5 - 1.0


def pixel_rays(calib: Calibration, width: int, height: int) -> np.ndarray:
    """(H*W, 3) unit ray directions in the vehicle frame, row-major pixels."""
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1)
    cam = pix @ np.linalg.inv(calib.cam_K).T
    cam /= np.linalg.norm(cam, axis=1, keepdims=True)
    return cam @ calib.cam_RT[:3, :3]  # camera -> vehicle: R^T


def _terrain_colour(p: np.ndarray, hf: HeightField, half_width: float, weather: str) -> np.ndarray:
    mat = hf.lookup("material", p[:, 0], p[:, 1]).astype(int)
    sev = hf.lookup("severity", p[:, 0], p[:, 1])
    colour = materials.table("colour")[mat] * (1 - 0.18 * sev)[:, None]
    scale = materials.table("texture_scale")[mat]
    amp = materials.table("texture")[mat]
    n1 = hash_noise(np.floor(p[:, 0] / scale), np.floor(p[:, 1] / scale), 1)
    n2 = hash_noise(np.floor(p[:, 0] / (4 * scale)), np.floor(p[:, 1] / (4 * scale)), 2)
    colour = colour * (1 + amp * (0.65 * n1 + 0.35 * n2))[:, None]
    grass = mat == materials.MATERIAL_INDEX["grass"]
    colour[grass] += np.outer(np.clip(n2[grass], 0, 1) * 0.12, (0.5, 0.35, 0.0))  # dry straw patches
    d = hf.lookup("track_d", p[:, 0], p[:, 1])
    ruts = (np.abs(np.abs(d) - 0.8) < 0.22) & (np.abs(d) < half_width) & ~grass
    colour[ruts] *= 0.86
    if weather == "rainy":
        colour *= 1 - CAMERA_WEATHER["rainy"].wet_darkening
    return colour


def render(
    *,
    hf: HeightField,
    parts: Parts,
    calib: Calibration,
    pose: np.ndarray,
    width: int,
    height: int,
    weather: str,
    illumination: str,
    sun_azimuth: float,
    half_width: float,
    rng: np.random.Generator,
    rays_vehicle: np.ndarray | None = None,
) -> CameraFrame:
    cw, il = CAMERA_WEATHER[weather], ILLUMINATION[illumination]
    R, t = pose[:3, :3], pose[:3, 3]
    dirs_v = pixel_rays(calib, width, height) if rays_vehicle is None else rays_vehicle
    dirs = dirs_v @ R.T  # (N, 3) world
    origin = R @ (-calib.cam_RT[:3, :3].T @ calib.cam_RT[:3, 3]) + t
    schedule = distance_schedule(0.3, MAX_DEPTH_M, 0.12, 0.03)
    hit = cast(origin, dirs, hf, parts, MAX_DEPTH_M, schedule)
    n = len(dirs)
    colour = np.zeros((n, 3))
    ok = hit.hit
    p = origin + np.where(ok, hit.t, 0)[:, None] * dirs
    terrain = ok & (hit.part < 0)
    objects = ok & (hit.part >= 0)
    colour[terrain] = _terrain_colour(p[terrain], hf, half_width, weather)
    if objects.any():
        pc = parts.colour[hit.part[objects]]
        q = p[objects]
        colour[objects] = (
            pc
            * (1 + 0.08 * hash_noise(np.floor(q[:, 0] * 8) + np.floor(q[:, 2] * 8) * 7919, np.floor(q[:, 1] * 8), 3))[
                :, None
            ]
        )

    el = np.radians(il.sun_elevation_deg)
    sun = np.array([np.cos(el) * np.cos(sun_azimuth), np.cos(el) * np.sin(sun_azimuth), np.sin(el)])
    lambert = np.clip(hit.normal @ sun, 0, None) if el > 0 else np.zeros(n)
    light = (
        cw.ambient * (0.65 + 0.35 * np.clip(hit.normal[:, 2], 0, 1)) + 1.1 * il.sun_strength * cw.sun_fraction * lambert
    )
    light = light * (0.5 + 0.5 * il.sun_strength) if illumination != "bright_light" else light
    if il.headlights > 0:  # headlights: a forward cone, falling off with distance
        fwd = R[:, 1]
        cone = np.clip((dirs @ fwd - 0.9) / 0.1, 0, 1) ** 2
        light = (
            light
            + il.headlights
            * 6.0
            * cone
            * np.minimum(1.0, (5.0 / np.maximum(hit.t, 0.1)) ** 2)
            / max(il.gain, 1e-3)
            * 0.05
        )
    shaded = colour * light[:, None] * np.array(il.tint)

    up = np.clip(dirs[:, 2] * 4, 0, 1)[:, None]
    sky = np.array(cw.sky_horizon) * (1 - up) + np.array(cw.sky_zenith) * up
    if illumination == "twilight":
        sky = sky * 0.8 + (1 - up) * np.array([0.35, 0.12, 0.0])
    if weather in ("cloudy", "rainy", "snowy"):
        az = np.arctan2(dirs[:, 1], dirs[:, 0])
        cloud = hash_noise(np.floor(az * 12), np.floor(dirs[:, 2] * 30), 4)
        sky = sky * (1 + 0.05 * cloud)[:, None]
    fog_colour = np.array(cw.sky_horizon) * (cw.ambient + 0.3 * il.sun_strength) * np.array(il.tint)
    transmit = np.where(ok, np.exp(-np.where(ok, hit.t, 0) / cw.visibility_m), 0.0)[:, None]
    out = shaded * transmit + fog_colour * (1 - transmit)
    out[~ok] = fog_colour if weather == "foggy" else sky[~ok] * np.array(il.tint)
    image = (out * il.gain).reshape(height, width, 3)
    image = _precipitation(image, weather, il.gain, rng)
    image = image + rng.normal(0, il.noise, image.shape)
    image = np.clip(image, 0, 1)
    cam = dirs_v @ calib.cam_RT[:3, :3].T
    depth = np.where(ok, hit.t * cam[:, 2], 0.0).reshape(height, width)
    obstacle = np.where(objects, parts.obstacle[np.maximum(hit.part, 0)], -1).reshape(height, width)
    surface = surface_classes(p, terrain, ok, hf, half_width).reshape(height, width)
    return CameraFrame(
        (image * 255 + 0.5).astype(np.uint8), depth.astype(np.float32), obstacle.astype(np.int32), surface
    )


def surface_classes(
    p: np.ndarray, terrain: np.ndarray, hit: np.ndarray, hf: HeightField, half_width: float
) -> np.ndarray:
    """(N,) uint8 per ray: ``ROAD`` where it meets the track surface (not an impassable patch), ``SKY`` where it
    meets nothing, else ``NON_ROAD`` (off-track ground, obstacles, vegetation)."""
    from wild_drive.data.orad3d.freespace import NON_ROAD, ROAD, SKY

    out = np.full(len(p), NON_ROAD, dtype=np.uint8)
    out[~hit] = SKY
    q = p[terrain]
    on_track = np.abs(hf.lookup("track_d", q[:, 0], q[:, 1])) <= half_width
    on_track &= hf.lookup("severity", q[:, 0], q[:, 1]) < 2.0  # impassable patches are not road
    out[np.flatnonzero(terrain)[on_track]] = ROAD
    return out


def _precipitation(image: np.ndarray, weather: str, gain: float, rng: np.random.Generator) -> np.ndarray:
    cw = CAMERA_WEATHER[weather]
    h, w = image.shape[:2]
    scale = h / 144
    level = max(gain, 0.25)
    if cw.streaks:
        count = int(cw.streaks * h * w / 1000)
        length = max(3, int(9 * scale))
        x0 = rng.uniform(0, w, count)
        y0 = rng.uniform(-length, h, count)
        steps = np.arange(length)
        xs = np.round(x0[:, None] + 0.25 * steps[None, :]).astype(int).ravel()
        ys = np.round(y0[:, None] + steps[None, :]).astype(int).ravel()
        keep = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        overlay = np.zeros((h, w))
        np.add.at(overlay, (ys[keep], xs[keep]), 1.0)
        overlay = np.clip(overlay, 0, 1)[..., None]
        image = image * (1 - 0.35 * overlay) + 0.35 * overlay * 0.85 * level
    if cw.flakes:
        count = int(cw.flakes * h * w / 1000)
        xs = rng.integers(0, w, count)
        ys = rng.integers(0, h, count)
        big = rng.random(count) < 0.3 * scale
        overlay = np.zeros((h, w))
        overlay[ys, xs] = 1.0
        overlay[np.minimum(ys[big] + 1, h - 1), xs[big]] = 1.0
        overlay[ys[big], np.minimum(xs[big] + 1, w - 1)] = 1.0
        overlay = overlay[..., None]
        image = image * (1 - 0.85 * overlay) + 0.85 * overlay * min(1.0, 1.2 * level)
    return image
