"""Surface materials: camera colour / texture, LiDAR reflectivity, roughness, traversability.

The table is the one place where a material's look in each sensor is set, so that a material is
recoverable from the camera (colour, texture) and from the LiDAR (intensity, height roughness).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DIFFICULTIES = ("easy", "moderate", "hard", "impassable")


@dataclass(frozen=True)
class Material:
    name: str
    colour: tuple[float, float, float]  # linear RGB in [0, 1]
    texture: float  # relative amplitude of the colour noise
    texture_scale: float  # metres per texture cell
    reflectivity: float  # LiDAR reflectivity in [0, 1]
    roughness: float  # height noise std, metres
    difficulty: int  # base index into DIFFICULTIES


MATERIALS: tuple[Material, ...] = (
    Material("dirt", (0.56, 0.46, 0.36), 0.10, 0.15, 0.30, 0.012, 0),
    Material("gravel", (0.62, 0.60, 0.57), 0.30, 0.05, 0.45, 0.030, 0),
    Material("grass", (0.30, 0.48, 0.18), 0.28, 0.08, 0.62, 0.045, 1),
    Material("mud", (0.30, 0.23, 0.17), 0.08, 0.30, 0.12, 0.020, 2),
    Material("sand", (0.82, 0.73, 0.52), 0.06, 0.25, 0.55, 0.008, 1),
    Material("snow", (0.92, 0.93, 0.96), 0.03, 0.40, 0.85, 0.010, 1),
    Material("rock", (0.46, 0.45, 0.44), 0.35, 0.30, 0.40, 0.090, 2),
)
MATERIAL_INDEX = {m.name: i for i, m in enumerate(MATERIALS)}


def table(attr: str) -> np.ndarray:
    """Per-material attribute as an array indexed by material id: (M,) or (M, 3)."""
    return np.array([getattr(m, attr) for m in MATERIALS], dtype=np.float64)


def difficulty_of(material: str, severity: int) -> str:
    """Base difficulty raised by a segment's severity, capped at hard (impassable is placed explicitly)."""
    return DIFFICULTIES[min(2, MATERIALS[MATERIAL_INDEX[material]].difficulty + severity)]
