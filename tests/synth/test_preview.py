"""``condition_frames``: one scene under several conditions, each condition's effect on its own sensor."""

from __future__ import annotations

import numpy as np
import pytest

from wild_drive.synth.preview import condition_frames


@pytest.fixture(scope="module")
def frames():
    return condition_frames([("cloudy", "daylight"), ("cloudy", "darkness"), ("foggy", "daylight")], preset="tiny")


def test_each_condition_is_rendered_and_labelled_as_asked(frames):
    assert [(f.weather, f.illumination) for f in frames] == [
        ("cloudy", "daylight"),
        ("cloudy", "darkness"),
        ("foggy", "daylight"),
    ]
    assert [(f.labels["weather"], f.labels["illumination"]) for f in frames] == [
        (f.weather, f.illumination) for f in frames
    ]
    assert all(f.image.shape == (72, 128, 3) and f.image.dtype == np.uint8 for f in frames)  # the tiny preset's camera


def test_darkness_darkens_the_camera_and_leaves_the_lidar_its_range(frames):
    day, night, _ = frames
    assert night.image.mean() < 0.5 * day.image.mean()
    reach = [np.linalg.norm(f.points[:, :2], axis=1).max() for f in (day, night)]
    assert reach[1] == pytest.approx(reach[0], rel=0.05)  # light is a camera effect only


def test_fog_shortens_the_lidar(frames):
    day, _, fog = frames
    reach = lambda f: np.percentile(np.linalg.norm(f.points[:, :2], axis=1), 99)  # noqa: E731
    assert reach(fog) < 0.6 * reach(day)


def test_an_unknown_condition_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="weathers"):
        condition_frames([("hail", "daylight")])
