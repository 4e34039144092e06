"""The labelled obstacle's location: from ``labels/<ts>.json`` to the sample, through the mirror and collate;
real ORFD frames have no such labels and so no target."""

from __future__ import annotations

import math

import pytest
import torch

from wild_drive.data.obstacle_location import obstacle_location
from wild_drive.synth.labels import location_bins


def test_range_and_bearing_become_vehicle_xy():
    x, y = obstacle_location({"obstacle_range_m": 10.0, "obstacle_bearing_deg": 90.0})
    assert x == pytest.approx(-10.0) and y == pytest.approx(0.0, abs=1e-9)  # positive bearing: to the left (x < 0)
    x, y = obstacle_location({"obstacle_range_m": 20.0, "obstacle_bearing_deg": -30.0})
    assert (x, y) == pytest.approx((10.0, 20.0 * math.cos(math.radians(30))))
    assert all(math.isnan(v) for v in obstacle_location({"obstacle_range_m": None, "obstacle_bearing_deg": None}))
    assert obstacle_location(None) is None and obstacle_location({"obstacle": "rock"}) is None  # the labels do not say
    with pytest.raises(ValueError, match=r"f\.json: obstacle_range_m 12 needs a numeric obstacle_bearing_deg"):
        obstacle_location({"obstacle_range_m": 12, "obstacle_bearing_deg": "left"}, "f.json")
    with pytest.raises(ValueError, match="is not a location"):
        obstacle_location({"obstacle_range_m": -1.0, "obstacle_bearing_deg": 0.0}, "f.json")


def bins(xy: torch.Tensor) -> tuple[str, str]:
    found = location_bins(*xy.tolist())
    return found["obstacle_direction"], found["obstacle_distance"]


@pytest.fixture(scope="module")
def located(tiny_orc2p):
    from wild_drive.data.dataset import ORC2PDataset

    return ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl", obstacle_location=True)


def test_every_sample_locates_the_obstacle_its_answers_name(located):
    from wild_drive.data.dataset import ORC2PDataset

    samples = [located[i] for i in range(len(located))]
    assert all(s["obstacle_xy"] is not None and s["obstacle_xy"].shape == (2,) for s in samples)
    assert {bins(s["obstacle_xy"]) for s in samples} - {("none", "none")}, "the tiny world has no obstacle"
    for s in samples:
        assert bins(s["obstacle_xy"]) == (s["labels"]["obstacle_direction"], s["labels"]["obstacle_distance"]), s[
            "timestamp"
        ]
    assert ORC2PDataset(located.manifest_path)[0]["obstacle_xy"] is None  # read only when asked


def test_the_mirror_reflects_the_location_with_the_answers(located):
    from wild_drive.data.augment.mirror import Mirror

    for index in range(len(located)):
        sample = located[index]
        if not torch.isnan(sample["obstacle_xy"]).any() and abs(float(sample["obstacle_xy"][0])) > 1.0:
            break
    else:
        pytest.fail("the tiny world has no obstacle off the centreline")
    out = Mirror(p=1.0)(sample, seed=0)
    assert torch.equal(out["obstacle_xy"], sample["obstacle_xy"] * torch.tensor([-1.0, 1.0]))
    assert bins(out["obstacle_xy"]) == (out["labels"]["obstacle_direction"], out["labels"]["obstacle_distance"])
    plain = dict(sample, obstacle_xy=None)
    assert Mirror(p=1.0)(plain, seed=0)["obstacle_xy"] is None


def test_collate_carries_the_locations_and_which_samples_have_one(located):
    from wild_drive.data.collate import collate

    with_target, without = located[0], dict(located[1], obstacle_xy=None)
    batch = collate([with_target, without])
    assert batch.extras["obstacle_present"].tolist() == [True, False]
    assert torch.equal(batch.extras["obstacle_xy"][0].nan_to_num(-99.0), with_target["obstacle_xy"].nan_to_num(-99.0))
    assert torch.isnan(batch.extras["obstacle_xy"][1]).all()
    assert "obstacle_xy" not in collate([without]).extras


def test_real_orfd_frames_have_no_location(orfd_sample, tmp_path):
    from wild_drive.data.dataset import ORC2PDataset
    from wild_drive.data.orad3d import Sequence

    sequence = Sequence(orfd_sample, "testing")
    frames = [sequence.frame(ts) for ts in sequence.timestamps]
    assert len(frames) == 2  # the two committed frames
    assert [ORC2PDataset.obstacle_targets(frame) for frame in frames] == [(None, None)] * 2


def test_the_obstacles_ahead_become_rows_of_x_y_and_role_code():
    from wild_drive.data.obstacle_location import ROLE_CODES, obstacle_roles

    labels = {
        "obstacles_ahead": [
            {"class": "rock", "x": -1.5, "y": 12.0, "range_m": 11.8, "role": "corridor"},
            {"class": "tree", "x": 9.0, "y": 30.0, "range_m": 31.0, "role": "off"},
        ]
    }
    rows = obstacle_roles(labels, "f.json")
    assert rows.dtype.name == "float32" and rows.tolist() == [
        [-1.5, 12.0, ROLE_CODES["corridor"]],
        [9.0, 30.0, ROLE_CODES["off"]],
    ]
    assert obstacle_roles({"obstacles_ahead": []}).shape == (0, 3)
    assert obstacle_roles(None) is None and obstacle_roles({"obstacle": "rock"}) is None  # the labels do not say
    with pytest.raises(ValueError, match=r"f\.json: obstacles_ahead\[1\] .* is not \{x, y, role in"):
        obstacle_roles(
            {"obstacles_ahead": [labels["obstacles_ahead"][0], {"x": 1.0, "y": 2.0, "role": "nearby"}]}, "f.json"
        )
    with pytest.raises(ValueError, match=r"f\.json: obstacles_ahead\[0\] has no finite x, y"):
        obstacle_roles({"obstacles_ahead": [{"x": float("nan"), "y": 2.0, "role": "off"}]}, "f.json")


def test_the_listed_obstacles_hold_the_chosen_one_and_follow_the_mirror(located):
    from wild_drive.data.augment.mirror import Mirror
    from wild_drive.data.collate import collate

    samples = [located[i] for i in range(len(located))]
    for s in samples:
        rows = s["obstacle_roles"]  # (K, 3)
        assert rows is not None and rows.shape[1] == 3 and set(rows[:, 2].tolist()) <= {1.0, 2.0, 3.0}
        counting = rows[rows[:, 2] < 3]
        if torch.isnan(s["obstacle_xy"]).any():
            assert len(counting) == 0, s["timestamp"]  # no answer: nothing that counts is in view
            continue
        # the answer's obstacle is one that counts: its centre has the answer's bearing bin
        assert s["labels"]["obstacle_direction"] in {bins(xy)[0] for xy in counting[:, :2]}, s["timestamp"]
        if (counting[:, 2] == 1).any():  # one on the corridor comes first
            on = counting[counting[:, 2] == 1]
            assert bins(s["obstacle_xy"])[0] in {bins(xy)[0] for xy in on[:, :2]}, s["timestamp"]
    sample = next(s for s in samples if len(s["obstacle_roles"]))
    out = Mirror(p=1.0)(sample, seed=0)
    torch.testing.assert_close(out["obstacle_roles"], sample["obstacle_roles"] * torch.tensor([-1.0, 1.0, 1.0]))
    batch = collate([sample, dict(samples[1], obstacle_roles=None)])
    assert batch.extras["obstacle_roles_present"].tolist() == [True, False]
    assert batch.extras["obstacle_roles"].shape == (2, len(sample["obstacle_roles"]), 3)
    torch.testing.assert_close(batch.extras["obstacle_roles"][0], sample["obstacle_roles"])
    assert not batch.extras["obstacle_roles"][1].any()  # padding: code 0
    assert "obstacle_roles" not in collate([dict(sample, obstacle_roles=None)]).extras
