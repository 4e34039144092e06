"""Weather and illumination per sequence, and what each does to the camera and the LiDAR.

Modality-specific effects (numbers per condition in the tables below):
- illumination scales the sunlight and ambient light of the camera only; darkness leaves a dim,
  noisy image with weak headlights and the LiDAR untouched;
- fog blends the image towards the fog colour with depth (visibility ~30 m), caps the LiDAR range
  and adds spurious near returns;
- rain adds bright streaks to the image and darkens wet surfaces; its LiDAR shows dropouts, a
  lower intensity on wet ground and clutter points in the air;
- snow adds flakes to the image; its LiDAR shows more dropouts and flake clutter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WEATHERS = ("sunny", "cloudy", "rainy", "snowy", "foggy")
ILLUMINATIONS = ("bright_light", "daylight", "twilight", "darkness")


@dataclass(frozen=True)
class CameraWeather:
    sky_zenith: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    sun_fraction: float  # share of direct sunlight that reaches the ground (clouds)
    ambient: float
    visibility_m: float  # exp(-d / V) haze / fog
    streaks: float  # rain streaks per 1000 pixels
    flakes: float  # snow flakes per 1000 pixels
    wet_darkening: float


@dataclass(frozen=True)
class LidarWeather:
    max_range_m: float
    dropout: float  # fraction of returns lost
    clutter: float  # fraction of rays returning from the air
    clutter_range_m: tuple[float, float]
    clutter_intensity: tuple[float, float]
    intensity_scale: float


CAMERA_WEATHER = {
    "sunny": CameraWeather((0.35, 0.55, 0.90), (0.72, 0.82, 0.95), 1.0, 0.30, 900.0, 0, 0, 0.0),
    "cloudy": CameraWeather((0.70, 0.72, 0.75), (0.84, 0.85, 0.86), 0.15, 0.62, 500.0, 0, 0, 0.0),
    "rainy": CameraWeather((0.42, 0.44, 0.47), (0.58, 0.60, 0.62), 0.05, 0.50, 160.0, 6.0, 0, 0.35),
    "snowy": CameraWeather((0.78, 0.79, 0.82), (0.88, 0.89, 0.91), 0.10, 0.66, 140.0, 0, 10.0, 0.0),
    "foggy": CameraWeather((0.76, 0.77, 0.78), (0.80, 0.81, 0.82), 0.05, 0.58, 30.0, 0, 0, 0.0),
}
LIDAR_WEATHER = {
    "sunny": LidarWeather(120.0, 0.00, 0.000, (1, 2), (0, 1), 1.00),
    "cloudy": LidarWeather(120.0, 0.00, 0.000, (1, 2), (0, 1), 1.00),
    "rainy": LidarWeather(90.0, 0.12, 0.015, (1.0, 15.0), (1, 12), 0.75),
    "snowy": LidarWeather(70.0, 0.18, 0.040, (1.0, 20.0), (20, 90), 0.95),
    "foggy": LidarWeather(32.0, 0.05, 0.030, (1.0, 6.0), (2, 15), 0.85),
}


@dataclass(frozen=True)
class Illumination:
    sun_elevation_deg: float
    sun_strength: float
    gain: float  # exposure of the whole image (sky included)
    tint: tuple[float, float, float]
    noise: float  # sensor noise std, in [0, 1] units after gain
    headlights: float


ILLUMINATION = {
    "bright_light": Illumination(60.0, 1.00, 1.10, (1.00, 1.00, 0.98), 0.008, 0.0),
    "daylight": Illumination(40.0, 0.70, 0.88, (1.00, 1.00, 1.00), 0.010, 0.0),
    "twilight": Illumination(6.0, 0.30, 0.42, (1.00, 0.78, 0.60), 0.020, 0.3),
    "darkness": Illumination(-20.0, 0.00, 0.05, (0.70, 0.75, 1.00), 0.030, 1.0),
}


def assign_conditions(n: int, rng: np.random.Generator) -> list[tuple[str, str]]:
    """(weather, illumination) for n sequences: every weather and illumination present when n >= 5, each as often
    as the others (up to one), and never sunny in darkness: a clear night looks like a cloudy one to the camera and
    the LiDAR alike, so no annotator could write it (ORAD-3D's text calls it cloudy-dark)."""
    weathers = [WEATHERS[i % len(WEATHERS)] for i in range(n)]
    illums = [ILLUMINATIONS[i % len(ILLUMINATIONS)] for i in range(n)]
    weathers = [weathers[i] for i in rng.permutation(n)]
    illums = [illums[i] for i in rng.permutation(n)]
    for i in range(n):  # swap a sunny night's darkness with the light of a sequence that is neither sunny nor dark
        if weathers[i] == "sunny" and illums[i] == "darkness":
            j = next((j for j in range(n) if weathers[j] != "sunny" and illums[j] != "darkness"), None)
            if j is None:
                raise ValueError(f"{n} sequences cannot avoid a sunny night")
            illums[i], illums[j] = illums[j], illums[i]
    return list(zip(weathers, illums))
