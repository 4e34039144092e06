"""Only what the sensors show is labelled: the shown-obstacle rule, and the label rules that use it."""

from __future__ import annotations

import numpy as np

from wild_drive.synth.camera import CameraFrame
from wild_drive.synth.lidar import LidarScan
from wild_drive.synth.visibility import MIN_RETURNS, shown_obstacles


def _camera(pixels: int, depth_m: float, index: int = 7, size=(144, 256)) -> CameraFrame:
    obstacle = np.full(size, -1, np.int32)
    obstacle.reshape(-1)[:pixels] = index
    depth = np.full(size, 50.0, np.float32)
    depth.reshape(-1)[:pixels] = depth_m
    return CameraFrame(np.zeros(size + (3,), np.uint8), depth, obstacle, np.zeros(size, np.uint8))


def _scan(ids: list[int]) -> LidarScan:
    return LidarScan(np.zeros((len(ids), 5), np.float32), np.array(ids, np.int32))


def test_lidar_returns_show_an_obstacle_from_a_handful_on():
    scan = _scan([3] * MIN_RETURNS + [4] * (MIN_RETURNS - 1) + [-1] * 50 + [-2] * 9)
    assert shown_obstacles(_camera(0, 10.0), scan, "sunny", "daylight") == {3}


def test_camera_pixels_show_an_obstacle_only_where_lit_and_clear():
    scan = _scan([-1] * 10)
    # 30 of 36864 pixels (0.08 %) at 20 m: seen in daylight, lost in fog (visibility 30 m) only beyond it
    assert shown_obstacles(_camera(30, 20.0), scan, "cloudy", "daylight") == {7}
    assert shown_obstacles(_camera(30, 20.0), scan, "foggy", "daylight") == {7}
    assert shown_obstacles(_camera(30, 40.0), scan, "foggy", "daylight") == set()
    # darkness: only what the headlights reach
    assert shown_obstacles(_camera(30, 20.0), scan, "cloudy", "darkness") == set()
    assert shown_obstacles(_camera(30, 10.0), scan, "cloudy", "darkness") == {7}
    # a speck: 10 pixels (0.03 %) is not an obstacle an annotator sees
    assert shown_obstacles(_camera(10, 10.0), scan, "sunny", "daylight") == set()


def test_an_obstacle_the_sensors_do_not_show_does_not_count(scene_factory):
    """The labelled obstacle, hidden from the rule, is replaced by the next candidate or by none, and listed as off."""
    from wild_drive.synth.labels import obstacle_labels

    seq, _ = scene_factory("cloudy", "daylight", seed=3, duration_s=30.0, frame_stride=10, block_probability=0.0)
    checked = 0
    for k in seq.frame_ticks:
        s, pose = float(seq.ego.s[k]), seq.ego.pose[k]
        everyone = {ob.index for ob in seq.obstacles}
        labels = obstacle_labels(seq.obstacles, seq.track, s, pose, everyone)
        if labels["obstacle_index"] is None:
            continue
        hidden = labels["obstacle_index"]
        without = obstacle_labels(seq.obstacles, seq.track, s, pose, everyone - {hidden})
        assert without["obstacle_index"] != hidden
        entry = [o for o in without["obstacles_ahead"] if o["x"] == labels["obstacles_ahead"][0]["x"]]
        assert all(
            o["role"] == "off"
            for o in without["obstacles_ahead"]
            if abs(o["x"] - round(float(_xy(seq, hidden, pose)[0]), 2)) < 1e-9
        ), entry
        nothing = obstacle_labels(seq.obstacles, seq.track, s, pose, set())
        assert nothing["obstacle"] == "none" and all(o["role"] == "off" for o in nothing["obstacles_ahead"])
        checked += 1
    assert checked >= 3


def _xy(seq, index, pose):
    from wild_drive.synth.labels import to_vehicle

    return to_vehicle(pose, seq.obstacles[index].xy)


def test_a_blocked_track_frees_the_side_away_from_the_blocks_offset(scene_factory):
    """A block set 0.4 m (the world's least) off the track centre leaves its free space on the other side, whatever
    the blocker (a barrier, a row of pedestrians or a herd reaching past the corridor's edges); a fallen tree's on
    the side away from its crown."""
    from wild_drive.synth.labels import drivable_labels

    placement = dict(
        first_event_m=[40.0, 40.0],
        block_at_m=[12.0, 12.0],
        block_offset_m=[0.4, 0.4],
        duration_s=30.0,
        frame_stride=10,
        block_probability=1.0,
    )
    classes = set()
    for seed in range(5, 17):
        seq, _ = scene_factory("cloudy", "daylight", seed=seed, **placement)
        blocks = [ob for ob in seq.obstacles if ob.role == "block"]
        if not blocks:
            continue
        k = int(np.argmin(np.abs(seq.ego.s - (seq.ego.s_stop - 1.0))))
        availability, free_space = drivable_labels(seq.obstacles, seq.track, float(seq.ego.s[k]), seq.ego.pose[k], None)
        assert availability == "blocked"
        if blocks[0].cls == "tree":  # its crown lies at one end: the way round is by the trunk's bare end
            crown = blocks[0].footprint[1]
            expected = "right" if (crown[2] + crown[3]) / 2 > blocks[0].d else "left"
        else:
            expected = "right" if blocks[0].d > 0 else "left"
        assert free_space == expected, (seed, blocks[0].cls, blocks[0].d)
        classes.add(blocks[0].cls)
    assert len(classes) >= 3, classes


def test_no_sunny_night_and_conditions_stay_balanced():
    """A clear night looks like a cloudy one to both sensors: no sequence is labelled sunny in darkness, in a split
    of any size, and every weather / illumination still appears as often as the others (up to one)."""
    from collections import Counter

    from wild_drive.synth.weather import ILLUMINATIONS, WEATHERS, assign_conditions

    for n in (4, 5, 48, 384):
        for seed in range(5):
            conditions = assign_conditions(n, np.random.default_rng(seed))
            assert ("sunny", "darkness") not in conditions
            weathers, illums = Counter(w for w, _ in conditions), Counter(i for _, i in conditions)
            assert max(weathers.values()) - min(weathers[w] for w in WEATHERS[: min(n, 5)]) <= 1
            assert max(illums.values()) - min(illums[i] for i in ILLUMINATIONS[: min(n, 4)]) <= 1
