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
        assert bins(s["obstacle_xy"]) == (s["labels"]["obstacle_direction"], s["labels"]["obstacle_distance"]), s["timestamp"]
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
    assert len(frames) == 6
    assert [ORC2PDataset.obstacle_xy(frame) for frame in frames] == [None] * 6
