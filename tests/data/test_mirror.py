"""``mirror``: the reflected scene stays consistent (pixels under projected points, answers, trajectory),
on the synthetic world and on the real ORFD calibration; only the training split is augmented."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wild_drive.build.qa import parse_caption, render_caption
from wild_drive.data.augment.mirror import Mirror, mirror_calibration, mirror_labels, mirror_value
from wild_drive.models.scene import project_to_pixels


def test_side_values_swap_and_others_stay():
    assert mirror_value("front_left") == "front_right"
    assert mirror_value("turn_right") == "turn_left"
    assert mirror_value("left") == "right"
    assert mirror_value("front") == "front" and mirror_value("partially_blocked") == "partially_blocked"
    labels = {
        "weather": "rainy",
        "free_space": "front_left",
        "obstacle_direction": "right",
        "action": "turn_left",
        "terrain": "dirt",
    }
    mirrored = mirror_labels(labels)
    assert mirrored == {
        "weather": "rainy",
        "free_space": "front_right",
        "obstacle_direction": "left",
        "action": "turn_right",
        "terrain": "dirt",
    }
    assert mirror_labels(mirrored) == labels


def pixels(points: np.ndarray, cam_K: np.ndarray, cam_RT: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    uv, in_front = project_to_pixels(
        torch.as_tensor(points)[None], torch.as_tensor(cam_K)[None], torch.as_tensor(cam_RT)[None]
    )
    return uv[0].numpy(), in_front[0].numpy()


def test_real_orfd_calibration_projects_reflected_points_to_flipped_columns(orfd_sample):
    from wild_drive.data.orad3d.calib import read_calibration

    calib = read_calibration(sorted((orfd_sample / "calib").glob("*.txt"))[0])
    width = 1280
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform(-15, 15, 200), rng.uniform(3, 40, 200), rng.uniform(-2, 2, 200)], axis=1)
    cam_K, cam_RT = mirror_calibration(calib.cam_K, calib.cam_RT, width)
    uv, front = pixels(points, calib.cam_K, calib.cam_RT)
    reflected = points * np.array([-1.0, 1.0, 1.0])
    uv_m, front_m = pixels(reflected, cam_K, cam_RT)
    assert front.any() and np.array_equal(front, front_m)
    np.testing.assert_allclose(uv_m[front, 0], width - uv[front, 0], atol=1e-6)
    np.testing.assert_allclose(uv_m[front, 1], uv[front, 1], atol=1e-6)
    twice = mirror_calibration(cam_K, cam_RT, width)
    np.testing.assert_allclose(twice[0], calib.cam_K)
    np.testing.assert_allclose(twice[1], calib.cam_RT)


@pytest.fixture(scope="module")
def dataset(tiny_orc2p):
    from wild_drive.data.dataset import ORC2PDataset

    return ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl")


def side_sample(dataset) -> dict:
    """A training sample whose answers name a side (so the mirror must change them)."""
    for index in range(len(dataset)):
        sample = dataset[index]
        if mirror_labels(sample["labels"]) != sample["labels"]:
            return sample
    pytest.fail("the tiny world has no sample with a left / right answer")


def test_mirrored_sample_is_consistent(dataset):
    sample = side_sample(dataset)
    out = Mirror(p=1.0)(sample, seed=3)
    assert torch.equal(out["image"], sample["image"].flip(-1))
    assert torch.equal(out["points"][:, 0], -sample["points"][:, 0]) and torch.equal(
        out["points"][:, 1:], sample["points"][:, 1:]
    )
    assert torch.equal(out["waypoints"][:, 0], -sample["waypoints"][:, 0]) and torch.equal(
        out["waypoints"][:, 1], sample["waypoints"][:, 1]
    )
    assert torch.equal(out["velocity"], sample["velocity"] * torch.tensor([-1.0, 1.0]))
    assert out["labels"] == mirror_labels(sample["labels"]) != sample["labels"]
    assert parse_caption(out["caption"]) == out["labels"] and out["caption"] == render_caption(out["labels"])
    from wild_drive.batch import ACTIONS

    assert ACTIONS[out["action"]] == out["labels"]["action"]
    assert sample["caption"] == render_caption(sample["labels"])  # the input is left as it was

    # every LiDAR point that lands in the image sees the same pixel before and after the reflection
    h, w = sample["image"].shape[-2:]
    uv, front = pixels(
        sample["points"][:, :3].double().numpy(), sample["cam_K"].double().numpy(), sample["cam_RT"].double().numpy()
    )
    uv_m, front_m = pixels(
        out["points"][:, :3].double().numpy(), out["cam_K"].double().numpy(), out["cam_RT"].double().numpy()
    )
    inside = front & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    inside &= np.abs(uv[:, 0] - np.round(uv[:, 0])) > 1e-3  # away from pixel borders (floor is exact there)
    assert inside.sum() > 100 and np.array_equal(front, front_m)
    cols, rows = np.floor(uv[inside, 0]).astype(int), np.floor(uv[inside, 1]).astype(int)
    cols_m, rows_m = np.floor(uv_m[inside, 0]).astype(int), np.floor(uv_m[inside, 1]).astype(int)
    assert torch.equal(sample["image"][:, rows, cols], out["image"][:, rows_m, cols_m])


def test_mirror_is_seeded_and_p_decides(dataset):
    sample = dataset[0]
    half = Mirror(p=0.5)
    flips = [torch.equal(half(sample, seed=s)["image"], sample["image"].flip(-1)) for s in range(40)]
    assert 5 < sum(flips) < 35
    assert [torch.equal(half(sample, seed=s)["image"], sample["image"].flip(-1)) for s in range(40)] == flips
    assert Mirror(p=0.0)(sample, seed=1) is sample
    with pytest.raises(ValueError, match="p must be in"):
        Mirror(p=1.5)


def test_datamodule_mirrors_only_the_training_split(tiny_orc2p):
    from wild_drive.data.dataset import ORC2PDataset
    from wild_drive.training.datamodule import ORC2PDataModule

    dm = ORC2PDataModule(manifest_dir=str(tiny_orc2p / "orc2p"), augmentations=[{"name": "mirror", "p": 1.0}])
    dm.setup("fit")
    dm.setup("test")
    assert [type(t).__name__ for t in dm.dataset("training").transforms] == ["Mirror"]
    assert dm.dataset("validation").transforms == [] and dm.dataset("testing").transforms == []
    plain = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl")
    assert torch.equal(dm.dataset("training")[0]["image"], plain[0]["image"].flip(-1))
    evaluating_training = ORC2PDataModule(
        manifest_dir=str(tiny_orc2p / "orc2p"), augmentations=["mirror"], test_split="training"
    )
    assert evaluating_training.dataset("training").transforms == []
