"""Planning targets from poses: B-spline waypoints at +1/+2/+5/+10 s, masks, velocity."""

from __future__ import annotations

import numpy as np
import pytest

from _build_motion import arc_ego_offset, arc_poses
from wild_drive.batch import HORIZONS_S
from wild_drive.build.trajectory import fit_path, future_points, past_velocity, planning_targets


@pytest.mark.parametrize("yaw_rate", [0.0, 0.12, -0.2])
def test_waypoints_match_known_motion_to_centimetres(yaw_rate):
    times = np.arange(0, 25.0, 0.1) + 0.013 * np.sin(np.arange(250))  # 10 Hz with a few ms jitter
    speed = 3.0
    poses = arc_poses(times, speed, yaw_rate, yaw0=0.4)
    waypoints, mask = future_points(poses, times, np.asarray(HORIZONS_S))
    for i in (0, 37, 120):
        for j, h in enumerate(HORIZONS_S):
            assert mask[i, j]
            np.testing.assert_allclose(waypoints[i, j], arc_ego_offset(h, speed, yaw_rate), atol=0.01)


def test_masks_at_sequence_end():
    times = np.arange(0, 12.0, 0.1)  # last pose at 11.9 s
    poses = arc_poses(times, 2.0, 0.05)
    _, mask = future_points(poses, times, np.asarray(HORIZONS_S))
    remaining = times[-1] - times  # seconds of future each frame has
    expected = remaining[:, None] >= np.asarray(HORIZONS_S)[None] - 1e-9
    np.testing.assert_array_equal(mask, expected)
    assert mask[0].all() and not mask[-1].any()
    assert mask[-11].tolist() == [True, False, False, False]  # 1.0 s left: only the +1 s point


def test_masked_waypoints_are_zero_and_valid_ones_are_not():
    times = np.arange(0, 6.0, 0.1)
    targets = planning_targets(arc_poses(times, 2.0, 0.0), times, HORIZONS_S, 0.5, 10.0)
    wp, mask = targets["waypoints"], targets["waypoint_mask"]
    assert np.all(wp[~mask] == 0)
    assert np.all(np.linalg.norm(wp[mask], axis=-1) > 1.0)
    assert targets["future"].shape == (len(times), 20, 2) and targets["future_mask"].shape == (len(times), 20)


def test_velocity_over_last_second():
    times = np.arange(0, 10.0, 0.1)
    speed, yaw_rate = 4.0, 0.1
    v = past_velocity(arc_poses(times, speed, yaw_rate), times)
    np.testing.assert_allclose(v[0], [0.0, 0.0])
    # After a second of history: displacement over the last second, seen from the current frame.
    back = arc_ego_offset(-1.0, speed, yaw_rate)  # where the vehicle was 1 s ago, in the current ego frame
    np.testing.assert_allclose(v[50], -back / 1.0, atol=1e-3)
    assert np.linalg.norm(v[5]) == pytest.approx(speed, rel=0.01)  # 0.5 s of history: same speed


def test_fit_path_rejects_bad_times():
    with pytest.raises(ValueError, match="strictly increasing"):
        fit_path(np.array([0.0, 0.1, 0.1]), np.zeros((3, 3)))
