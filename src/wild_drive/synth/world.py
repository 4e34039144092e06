"""One synthetic sequence: scene (track, terrain, obstacles), ego path, and its frames.

``build_sequence(spec, cfg)`` makes the scene and the 10 Hz ego path; ``render_frame`` produces the
camera image, LiDAR scan and labels of one tick. Everything is a function of the sequence seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wild_drive.data.orad3d.calib import Calibration

from .camera import CameraFrame, render
from .labels import frame_labels
from .lidar import LidarScan, scan
from .motion import EgoPath, simulate
from .obstacles import OBSTACLE_CLASSES, Obstacle, populate
from .raycast import Parts
from .rig import make_calibration
from .terrain import HeightField, Track, make_heightfield, make_track
from .visibility import shown_obstacles

# Ground materials off the track by weather (snow covers the ground when it snows).
GROUND = {"snowy": {"snow": 0.85, "rock": 0.15}, "default": {"grass": 0.7, "dirt": 0.15, "rock": 0.1, "sand": 0.05}}
TRACK = {
    "snowy": {"snow": 0.5, "mud": 0.2, "dirt": 0.2, "rock": 0.1},
    "rainy": {"mud": 0.35, "dirt": 0.25, "gravel": 0.2, "grass": 0.1, "rock": 0.1},
    "default": {"dirt": 0.25, "gravel": 0.2, "grass": 0.15, "sand": 0.15, "mud": 0.1, "rock": 0.15},
}
EVENT_CLASSES = {
    "beside": ("vehicle", "pedestrian", "animal", "rock", "tree", "pole", "building", "unknown"),
    "partial": ("vehicle", "pedestrian", "animal", "rock", "unknown", "tree", "pole"),
}
BLOCK_CLASSES = ("vehicle", "tree", "rock", "unknown", "animal", "pedestrian", "terrain")


@dataclass
class SequenceSpec:
    split: str
    name: str
    index: int
    weather: str
    illumination: str
    seed: int
    start_ms: int


@dataclass
class Sequence:
    spec: SequenceSpec
    track: Track
    hf: HeightField
    obstacles: list[Obstacle]
    parts: Parts
    ego: EgoPath
    calib: Calibration
    stamps: np.ndarray  # (T,) int64 ms per tick
    frame_ticks: np.ndarray  # (F,) tick indices that get sensor frames
    sun_azimuth: float
    impassable_from: float | None
    impassable_material: str = "mud"
    cache: dict = field(default_factory=dict)


def block_position(rng: np.random.Generator, cfg) -> float:
    """Arc length of a track block: ``block_at_m`` if set, else 15 m plus 45-80 % of the frames' reach at moderate speed."""
    if cfg.block_at_m is not None:
        return float(rng.uniform(*cfg.block_at_m))
    frames_reach = 0.75 * cfg.speeds.moderate * cfg.duration_s
    return float(rng.uniform(0.45, 0.8) * frames_reach + 15.0)


def build_sequence(spec: SequenceSpec, cfg) -> Sequence:
    rng = np.random.default_rng(spec.seed)
    dt = 1.0 / cfg.rate_hz
    n_frames = int(round(cfg.duration_s * cfg.rate_hz / cfg.frame_stride))
    n_ticks = (n_frames - 1) * cfg.frame_stride + 1 + int(round(cfg.pose_tail_s * cfg.rate_hz))
    expected = cfg.speeds.easy * n_ticks * dt
    length = expected + 80.0
    key = spec.weather if spec.weather in TRACK else "default"
    track = make_track(
        length,
        rng,
        width=rng.uniform(*cfg.track_width_m),
        max_curvature=cfg.max_curvature,
        track_materials=dict(TRACK[key]),
        segment_m=tuple(cfg.segment_m),
        severity_p=cfg.severity_p,
    )
    # Events on / beside the track, and perhaps a block the vehicle will stop at.
    events, s = [], rng.uniform(*cfg.first_event_m)
    block = None
    if rng.random() < cfg.block_probability:
        cls = BLOCK_CLASSES[rng.integers(len(BLOCK_CLASSES))]
        block = (block_position(rng, cfg), cls)
    while s < length - 20:
        if block is not None and s > block[0] - 25:
            break
        u = rng.random()
        role = (
            "partial"
            if u < cfg.partial_probability
            else "beside"
            if u < cfg.partial_probability + cfg.beside_probability
            else None
        )
        if role is not None:
            classes = EVENT_CLASSES[role]
            events.append((float(s), role, classes[rng.integers(len(classes))]))
        s += rng.uniform(*cfg.event_spacing_m)
    impassable_from = block[0] if block is not None and block[1] == "terrain" else None
    imp_material = "rock" if key == "default" and rng.random() < 0.3 else "mud"
    hf = make_heightfield(
        track,
        rng,
        margin_m=cfg.margin_m,
        res=cfg.grid_res_m,
        hill_amplitude=cfg.hill_amplitude_m,
        ground_materials=dict(GROUND.get(key, GROUND["default"])),
        impassable_from=impassable_from,
        impassable_material=imp_material,
    )
    obstacle_block = block if block is not None and block[1] != "terrain" else None
    obstacles, parts = populate(
        track,
        hf,
        rng,
        events=events,
        tree_spacing_m=cfg.tree_spacing_m,
        pole_line=bool(rng.random() < 0.5),
        buildings=int(rng.integers(0, 3)),
        block=obstacle_block,
        end_s=length,
        beside_offset_m=tuple(cfg.beside_offset_m),
        partial_inset_m=tuple(cfg.partial_inset_m),
        block_offset_m=tuple(cfg.block_offset_m),
    )
    speeds = {"easy": cfg.speeds.easy, "moderate": cfg.speeds.moderate, "hard": cfg.speeds.hard, "impassable": 0.0}
    ego = simulate(
        track,
        hf,
        obstacles,
        rng,
        n_ticks=n_ticks,
        dt=dt,
        speeds=speeds,
        lateral_accel=cfg.lateral_accel,
        stop_gap_m=cfg.stop_gap_m,
        impassable_from=impassable_from,
    )
    calib = make_calibration(cfg.image_width, cfg.image_height, rng)
    jitter = rng.integers(-3, 4, n_ticks)
    stamps = spec.start_ms + np.arange(n_ticks) * int(round(1000 * dt)) + jitter
    return Sequence(
        spec,
        track,
        hf,
        obstacles,
        parts,
        ego,
        calib,
        stamps.astype(np.int64),
        np.arange(n_frames) * cfg.frame_stride,
        float(rng.uniform(0, 2 * np.pi)),
        impassable_from,
        imp_material,
    )


@dataclass
class FrameData:
    tick: int
    timestamp: int
    camera: CameraFrame
    lidar: LidarScan
    labels: dict


def render_frame(seq: Sequence, tick: int, cfg) -> FrameData:
    spec = seq.spec
    rng = np.random.default_rng([spec.seed, tick])
    pose = seq.ego.pose[tick]
    if "rays" not in seq.cache:
        from .camera import pixel_rays

        seq.cache["rays"] = pixel_rays(seq.calib, cfg.image_width, cfg.image_height)
    camera = render(
        hf=seq.hf,
        parts=seq.parts,
        calib=seq.calib,
        pose=pose,
        width=cfg.image_width,
        height=cfg.image_height,
        weather=spec.weather,
        illumination=spec.illumination,
        sun_azimuth=seq.sun_azimuth,
        half_width=seq.track.width / 2,
        rng=rng,
        rays_vehicle=seq.cache["rays"],
    )
    lidar = scan(
        hf=seq.hf,
        parts=seq.parts,
        calib=seq.calib,
        pose=pose,
        weather=spec.weather,
        azimuth_res_deg=cfg.lidar.azimuth_res_deg,
        max_range_m=cfg.lidar.max_range_m,
        rng=rng,
    )
    labels = frame_labels(
        weather=spec.weather,
        illumination=spec.illumination,
        track=seq.track,
        obstacles=seq.obstacles,
        s=float(seq.ego.s[tick]),
        d=float(seq.ego.d[tick]),
        v=float(seq.ego.v[tick]),
        poses=seq.ego.pose,
        k=tick,
        impassable_from=seq.impassable_from,
        impassable_material=seq.impassable_material,
        shown=shown_obstacles(camera, lidar, spec.weather, spec.illumination),
    )
    assert labels["obstacle"] in ("none",) + OBSTACLE_CLASSES
    return FrameData(tick, int(seq.stamps[tick]), camera, lidar, labels)
