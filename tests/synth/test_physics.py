"""Physics: each weather / illumination leaves its trace in the modality it should touch."""

from __future__ import annotations

import numpy as np
import pytest

from wild_drive.synth.world import render_frame


def _frame(scene_factory, weather, illumination, tick=6):
    # The same scene (seed) under each condition: only the condition differs.
    seq, cfg = scene_factory(weather, illumination, seed=3)
    return render_frame(seq, tick, cfg)


def _brightness(frame):
    return float(frame.camera.image.mean()) / 255


def _high_freq(frame):
    """Mean |pixel - mean of its 4 neighbours| relative to the brightness, over the upper half
    (sky and far field: smooth without precipitation)."""
    img = frame.camera.image.astype(np.float64).mean(2)
    img = img[: img.shape[0] // 2] / img.mean()
    return float(
        np.abs(img[1:-1, 1:-1] - 0.25 * (img[:-2, 1:-1] + img[2:, 1:-1] + img[1:-1, :-2] + img[1:-1, 2:])).mean()
    )


def _speckle(frame):
    """Fraction of pixels brighter than both horizontal neighbours by 0.1 (of full scale): rain
    streaks and snow flakes are thin bright marks."""
    img = frame.camera.image.astype(np.float64).mean(2) / 255
    mid = img[:, 1:-1]
    return float(((mid - img[:, :-2] > 0.1) & (mid - img[:, 2:] > 0.1)).mean())


def _ranges(frame):
    return np.linalg.norm(frame.lidar.points_raw[:, :3], axis=1)


def test_darkness_ruins_the_camera_not_the_lidar(scene_factory):
    day = _frame(scene_factory, "cloudy", "daylight")
    dark = _frame(scene_factory, "cloudy", "darkness")
    assert _brightness(dark) < 0.25 * _brightness(day)
    assert len(dark.lidar.points_raw) == len(day.lidar.points_raw)
    assert np.array_equal(dark.lidar.points_raw, day.lidar.points_raw)


def test_fog_shortens_lidar_range_and_lowers_contrast(scene_factory):
    clear = _frame(scene_factory, "cloudy", "daylight")
    fog = _frame(scene_factory, "foggy", "daylight")
    assert _ranges(fog).max() < 35 < _ranges(clear).max()
    near_air = lambda f: int(((_ranges(f) < 6) & (f.lidar.points_raw[:, 2] > -0.8)).sum())  # noqa: E731
    assert near_air(fog) > near_air(clear) + 10  # spurious near returns
    assert fog.camera.image.std() < 0.7 * clear.camera.image.std()


@pytest.mark.parametrize("weather", ["rainy", "snowy"])
def test_precipitation_streaks_and_lidar_clutter(scene_factory, weather):
    base = _frame(scene_factory, "cloudy", "daylight")
    wet = _frame(scene_factory, weather, "daylight")
    assert _speckle(wet) > 1.5 * _speckle(base)  # streaks / flakes in the image (measured ~2x)
    assert len(wet.lidar.points_raw) < 0.97 * len(base.lidar.points_raw)  # dropouts (net of clutter)
    air = lambda f: int(((_ranges(f) < 15) & (f.lidar.points_raw[:, 2] > 0.0)).sum())  # noqa: E731
    assert air(wet) > air(base) + 20  # clutter in the air


def test_sunny_sky_is_blue_cloudy_is_grey_lidar_the_same(scene_factory):
    sunny = _frame(scene_factory, "sunny", "daylight")
    cloudy = _frame(scene_factory, "cloudy", "daylight")
    top = lambda f: f.camera.image[:5].reshape(-1, 3).astype(float).mean(0)  # noqa: E731
    assert top(sunny)[2] - top(sunny)[0] > 40 > top(cloudy)[2] - top(cloudy)[0]
    assert len(sunny.lidar.points_raw) == len(cloudy.lidar.points_raw)


def test_every_weather_has_a_distinct_trace(scene_factory):
    stats = {}
    for weather in ("sunny", "cloudy", "rainy", "snowy", "foggy"):
        f = _frame(scene_factory, weather, "daylight")
        stats[weather] = (
            round(_brightness(f), 3),
            round(_high_freq(f), 4),
            len(f.lidar.points_raw),
            round(float(_ranges(f).max()), 1),
        )
    assert len(set(stats.values())) == 5, stats
