"""One synthetic scene seen under chosen weathers and illuminations, in memory (nothing written).

    from wild_drive.synth.preview import condition_frames
    frames = condition_frames([("sunny", "daylight"), ("foggy", "daylight"), ("cloudy", "darkness")])
    frames[1].image   # (H, W, 3) uint8; frames[1].points (N, 5) vehicle frame

A world's sequences each draw their own condition (``weather.assign_conditions``), so a small world shows only a
few; this renders one frame of one sequence under each condition asked for, to compare what a condition does to
the camera and the LiDAR at the same place. The scene (track, ground materials, obstacles, ego path) is the one
its own condition built: only the sensors' weather and light change between the frames.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np


@dataclass
class ConditionFrame:
    weather: str
    illumination: str
    image: np.ndarray  # (H, W, 3) uint8
    points: np.ndarray  # (N, 5) float32 x, y, z, intensity, ring in the vehicle frame (X right, Y forward, Z up)
    labels: dict[str, Any]


def condition_frames(
    conditions: Iterable[tuple[str, str]],
    *,
    preset: str = "tiny",
    seed: int = 0,
    sequence: int = 0,
    tick: int = 0,
    **overrides: Any,
) -> list[ConditionFrame]:
    """Frame ``tick`` of the world's ``sequence``-th sequence (``preset``, ``seed``, world ``overrides`` as in
    :func:`wild_drive.synth.make_world`) under each ``(weather, illumination)`` of ``conditions``, in order."""
    from . import sequence_specs
    from .presets import load_config
    from .weather import ILLUMINATIONS, WEATHERS
    from .world import build_sequence, render_frame

    conditions = [(str(w), str(i)) for w, i in conditions]
    for weather, illumination in conditions:
        if weather not in WEATHERS or illumination not in ILLUMINATIONS:
            raise ValueError(
                f"condition_frames: ({weather!r}, {illumination!r}) is not a condition "
                f"(weathers {list(WEATHERS)}, illuminations {list(ILLUMINATIONS)})"
            )
    cfg = load_config(preset, **overrides)
    specs = sequence_specs(cfg, seed)
    if not 0 <= sequence < len(specs):
        raise ValueError(f"condition_frames: sequence {sequence} is not among the world's {len(specs)} sequences")
    scene = build_sequence(specs[sequence], cfg.world)
    if not 0 <= tick < len(scene.stamps):
        raise ValueError(f"condition_frames: tick {tick} is past the sequence's {len(scene.stamps)} ticks")
    frames = []
    for weather, illumination in conditions:
        scene.spec = replace(specs[sequence], weather=weather, illumination=illumination)
        frame = render_frame(scene, tick, cfg.world)
        points = frame.lidar.points_raw.copy()
        points[:, :3] = scene.calib.lidar_to_vehicle(points[:, :3].astype(np.float64))
        frames.append(ConditionFrame(weather, illumination, frame.camera.image, points, frame.labels))
    return frames


__all__ = ["ConditionFrame", "condition_frames"]
