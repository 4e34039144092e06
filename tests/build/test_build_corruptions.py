"""Corruptions change only their modality, are deterministic per seed; ModalityDrop is 1/3 each."""

from __future__ import annotations

import pytest
import torch

from wild_drive.data.corruptions.base import availability_label, build_corruption
from wild_drive.data.corruptions.modality_drop import ModalityDrop
from wild_drive.registry import names

CAMERA = ["camera_blackout", "overexposure", "motion_blur", "gaussian_noise", "lens_occlusion", "haze"]
LIDAR = ["beam_loss", "point_dropout", "sparse_beams", "crosstalk", "lidar_failure"]


def make_sample(seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    xy = torch.linspace(0, 1, 96)
    image = torch.stack(
        [xy[None, :].expand(54, 96), xy[:54, None].expand(54, 96), torch.rand(54, 96, generator=g)]
    )  # (3, 54, 96)
    ring = torch.arange(40).repeat_interleave(50).float()[:, None]
    xyz = torch.randn(2000, 3, generator=g) * 15
    points = torch.cat([xyz, torch.rand(2000, 1, generator=g) * 255, ring], dim=1)  # (2000, 5)
    return {"image": image, "points": points, "camera_present": True, "lidar_present": True, "caption": "x"}


def test_all_corruptions_are_registered():
    assert set(CAMERA + LIDAR) <= set(names("corruption"))


@pytest.mark.parametrize("name", CAMERA + LIDAR)
@pytest.mark.parametrize("severity", [1, 3, 5])
def test_changes_only_its_modality_and_is_deterministic(name, severity):
    sample = make_sample()
    original = {k: (v.clone() if torch.is_tensor(v) else v) for k, v in sample.items()}
    corruption = build_corruption(name, severity)
    a, b = corruption(sample, seed=7), corruption(sample, seed=7)
    others = [corruption(sample, seed=s) for s in range(8, 13)]
    for key, value in original.items():  # the input sample is untouched
        assert torch.equal(sample[key], value) if torch.is_tensor(value) else sample[key] == value
    changed, kept = ("image", "points") if corruption.modality == "camera" else ("points", "image")
    assert torch.equal(a[kept], sample[kept])
    assert a[changed].shape != sample[changed].shape or not torch.equal(a[changed], sample[changed])
    assert torch.equal(a[changed], b[changed])
    if name not in ("camera_blackout", "lidar_failure", "overexposure", "haze"):  # the random ones depend on the seed
        assert any(c[changed].shape != a[changed].shape or not torch.equal(a[changed], c[changed]) for c in others)
    other = "lidar_present" if corruption.modality == "camera" else "camera_present"
    assert a[other] is True
    if name == "camera_blackout":
        assert a["camera_present"] is False and a["image"].abs().sum() == 0
    if name == "lidar_failure":
        assert a["lidar_present"] is False and a["points"].shape == (0, 5)
    if corruption.modality == "camera":
        assert a["image"].min() >= 0 and a["image"].max() <= 1


@pytest.mark.parametrize("name", ["gaussian_noise", "point_dropout", "beam_loss", "lens_occlusion"])
def test_severity_increases_damage(name):
    sample = make_sample()
    damage = []
    for severity in (1, 5):
        out = build_corruption(name, severity)(sample, seed=3)
        key = build_corruption(name, severity).modality
        damage.append(
            (out["image"] - sample["image"]).abs().mean().item()
            if key == "camera"
            else len(sample["points"]) - len(out["points"])
        )
    assert damage[1] > damage[0]


def test_beam_ops_act_on_whole_rings():
    sample = make_sample()
    out = build_corruption("sparse_beams", 3)(sample, seed=1)  # stride 4
    rings = out["points"][:, 4].long().unique()
    assert len(rings) == 10 and len((rings % 4).unique()) == 1
    lost = build_corruption("beam_loss", 5)(sample, seed=1)
    assert len(lost["points"][:, 4].unique()) == 40 - 28


def test_beam_ops_need_the_ring():
    sample = make_sample()
    sample["points"] = sample["points"][:, :4]
    with pytest.raises(ValueError, match="ring"):
        build_corruption("beam_loss", 2)(sample, seed=0)


def test_bad_severity_is_an_error():
    with pytest.raises(ValueError, match="severity"):
        build_corruption("haze", 6)


def test_modality_drop_frequencies_are_a_third_each():
    drop = ModalityDrop()
    sample = make_sample()
    counts = [0, 0, 0]
    n = 3000
    for seed in range(n):
        out = drop(sample, seed=seed)
        counts[out["availability"]] += 1
        assert out["availability"] == availability_label(out["camera_present"], out["lidar_present"])
        if not out["camera_present"]:
            assert out["image"].abs().sum() == 0 and torch.equal(out["points"], sample["points"])
        if not out["lidar_present"]:
            assert len(out["points"]) == 0 and torch.equal(out["image"], sample["image"])
    # binomial sd of a third over 3000 draws is ~0.0086: 4 sd
    assert all(abs(c / n - 1 / 3) < 0.035 for c in counts), counts
    assert drop(sample, seed=11)["availability"] == drop(sample, seed=11)["availability"]


def test_modality_drop_keeps_an_already_missing_modality_missing():
    sample = {**make_sample(), "camera_present": False}
    outs = [ModalityDrop()(sample, seed=s) for s in range(50)]
    assert all(o["lidar_present"] and not o["camera_present"] and o["availability"] == 0 for o in outs)


def test_availability_label_order():
    assert [availability_label(False, True), availability_label(True, False), availability_label(True, True)] == [
        0,
        1,
        2,
    ]
    with pytest.raises(ValueError):
        availability_label(False, False)
