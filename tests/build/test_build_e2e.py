"""End to end: the Hydra app on the tiny world, the manifests against poses.txt, Dataset + collate."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from _build_world import copy_world
from wild_drive.batch import HORIZONS_S, SLOTS, Batch
from wild_drive.build import qa
from wild_drive.build.pipeline import build_benchmark
from wild_drive.data.collate import collate
from wild_drive.data.dataset import ORC2PDataset
from wild_drive.data.orad3d import ORAD3D, read_poses

SPLITS = ("training", "validation", "testing")


@pytest.fixture(scope="module")
def built(tiny_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("orc2p")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "wild_drive.build",
            f"root={tiny_world}",
            f"out_dir={out}",
            "poses=file",
            "build.progress=false",
            f"hydra.run.dir={out / 'hydra'}",
        ],
        cwd=out,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return out, run.stdout


@pytest.mark.slow
def test_writes_three_manifests_and_metadata(built, tiny_world):
    out, stdout = built
    assert "skipped 0 frame(s)" in stdout
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["root"] == str(tiny_world.resolve())
    for split in SPLITS:
        records = [json.loads(line) for line in (out / f"{split}.jsonl").read_text().splitlines()]
        frames = sum(len(s.timestamps) for s in ORAD3D(tiny_world).sequences(split))
        assert len(records) == meta["counts"][split]["samples"] == frames
        for r in records[:5]:
            assert set(r["labels"]) == set(SLOTS) and len(str(r["timestamp"])) == 13
            assert qa.parse_caption(r["caption"]) == r["labels"]
            assert len(r["waypoints"]) == len(r["waypoint_mask"]) == len(HORIZONS_S) and len(r["velocity"]) == 2
            assert (tiny_world / r["paths"]["image"]).is_file()
        dist = meta["label_distribution"][split]
        assert sum(dist["action"].values()) == len(records)
    traj = np.load(out / "trajectory_set.npy")
    assert traj.shape[1:] == (len(HORIZONS_S), 2) and traj.shape[0] == meta["trajectory_set"]["shape"][0]
    assert len(meta["action_vocabulary"]["centres"]) == len(meta["action_vocabulary"]["centre_actions"]) > 0


@pytest.mark.slow
def test_waypoints_match_poses_txt_to_centimetres(built, tiny_world):
    """Ground truth: poses.txt (10 Hz, jittered stamps) linearly interpolated at t + h, seen from the pose at t."""
    out, _ = built
    checked = 0
    for line in (out / "training.jsonl").read_text().splitlines()[::7]:
        r = json.loads(line)
        poses = read_poses(tiny_world / r["split"] / r["sequence"] / "poses.txt")
        stamps = np.array(sorted(poses))
        xyz = np.stack([poses[t][:3, 3] for t in stamps])
        now = poses[r["timestamp"]]
        for h, wp, valid in zip(HORIZONS_S, r["waypoints"], r["waypoint_mask"]):
            query = r["timestamp"] + h * 1000
            assert valid == (query <= stamps[-1])
            if valid:
                later = np.array([np.interp(query, stamps, xyz[:, k]) for k in range(3)])
                truth = (now[:3, :3].T @ (later - now[:3, 3]))[:2]  # ego frame of the current pose
                np.testing.assert_allclose(wp, truth, atol=0.01)
                checked += 1
    assert checked > 10


@pytest.mark.slow
def test_dataset_and_collate_make_a_batch(built):
    out, _ = built
    ds = ORC2PDataset(
        out / "training.jsonl", image_size=(36, 64), transforms=["modality_drop", {"name": "beam_loss", "severity": 2}]
    )
    s = ds[0]
    assert s["image"].shape == (3, 36, 64) and s["image"].dtype == torch.float32
    assert s["points"].shape[1] == 5 and 0.0 <= float(s["image"].min()) <= float(s["image"].max()) <= 1.0
    raw = ORC2PDataset(out / "training.jsonl")[0]
    scale = np.array([64 / raw["image"].shape[2], 36 / raw["image"].shape[1]])
    np.testing.assert_allclose(
        s["cam_K"][[0, 1], [0, 1]].numpy(), raw["cam_K"][[0, 1], [0, 1]].numpy() * scale, rtol=1e-5
    )
    batch = collate([ds[i] for i in range(4)], max_points=2000)
    assert isinstance(batch, Batch) and batch.size == 4
    assert batch.points.shape[0] == 4 and batch.points.shape[2] == 4 and batch.points.shape[1] <= 2000
    assert batch.image.shape == (4, 3, 36, 64) and batch.waypoints.shape == (4, len(HORIZONS_S), 2)
    assert batch.caption[0] == ds.records[0]["caption"]
    again = ORC2PDataset(out / "training.jsonl", image_size=(36, 64), transforms=["modality_drop"])
    assert [again[i]["camera_present"] for i in range(6)] == [again[i]["camera_present"] for i in range(6)]


def test_kiss_icp_poses_on_one_sequence(tiny_world, tmp_path):
    root = copy_world(tiny_world, tmp_path / "root", {"testing": None})
    vocab = tmp_path / "vocab.json"  # no training split here: reuse a rule-only vocabulary
    vocab.write_text(
        json.dumps(
            {
                "action_vocabulary": {
                    "centres": [],
                    "centre_actions": [],
                    "step_s": 0.5,
                    "future_steps": 20,
                    "rule": {"stop_speed": 0.5, "turn_angle_deg": 12.0},
                }
            }
        )
    )
    meta = build_benchmark(
        root, tmp_path / "out", poses="kiss_icp", vocab_from=vocab, progress=False, log=lambda *_: None
    )
    ((key, ate),) = meta["ate"].items()
    print(f"KISS-ICP on {key}: ATE {ate['ate_rmse_m']:.3f} m over {ate['path_length_m']:.1f} m")
    seq = ORAD3D(root).sequences("testing")[0]
    assert ate["frames"] == len(seq.timestamps)
    # The odometry path (reader -> vehicle-frame points -> KISS-ICP -> poses) must move the right way
    # and beat standing still; a wrong frame (raw LiDAR X left / Y back) reverses the direction.
    reference = np.stack([seq.poses()[t] for t in seq.timestamps])[:, :3, 3]
    estimate = np.array(
        [
            r["pose"]
            for r in (json.loads(line) for line in (tmp_path / "out" / "testing.jsonl").read_text().splitlines())
        ]
    )[:, :3, 3]
    direction = reference[-1] / np.linalg.norm(reference[-1])
    assert estimate[-1] @ direction / np.linalg.norm(estimate[-1]) > 0.95
    assert ate["ate_rmse_m"] < np.sqrt(np.mean(np.sum(reference**2, axis=1)))  # standing still's ATE
    records = [json.loads(line) for line in (tmp_path / "out" / "testing.jsonl").read_text().splitlines()]
    times = np.array([r["time_s"] for r in records])
    remaining = times[-1] - times
    np.testing.assert_array_equal(
        np.array([r["waypoint_mask"] for r in records]), remaining[:, None] >= np.array(HORIZONS_S)[None] - 1e-6
    )
    assert records[-1]["action_source"] == "none" and not any(records[-1]["waypoint_mask"])
    assert records[0]["velocity"] == [0.0, 0.0]
