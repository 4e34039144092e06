"""Round trip: the synthetic world writes ORAD-3D files, the reader reads back the same values."""

from __future__ import annotations

import numpy as np
import pytest

from wild_drive.data.orad3d import ORAD3D


@pytest.fixture(scope="module")
def world(tiny_world):
    return tiny_world


def test_layout_and_values_match_the_simulation(world):
    from wild_drive.synth import sequence_specs
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.world import build_sequence, render_frame
    from wild_drive.synth.writer import relative_poses

    ds = ORAD3D(world)
    assert ds.splits == ["training", "validation", "testing"]
    cfg = load_config("tiny")
    spec = sequence_specs(cfg, 0)[0]
    seq = ds.sequences("training")[0]
    assert seq.name == spec.name
    sim = build_sequence(spec, cfg.world)
    assert seq.timestamps == [int(sim.stamps[k]) for k in sim.frame_ticks]
    assert np.all(np.diff(seq.timestamps) > 80)
    poses = seq.poses()
    rel = relative_poses(sim.ego.pose)
    assert len(poses) == len(sim.stamps)  # poses run past the last frame (pose_tail_s)
    for k in (0, 5, len(rel) - 1):
        assert np.allclose(poses[int(sim.stamps[k])], rel[k], atol=1e-5)
    assert np.allclose(poses[seq.timestamps[0]], np.eye(4), atol=1e-6)
    tick = int(sim.frame_ticks[3])
    frame = seq.frame(int(sim.stamps[tick]))
    truth = render_frame(sim, tick, cfg.world)
    assert np.array_equal(frame.points_raw(), truth.lidar.points_raw)
    assert np.array_equal(frame.image(), truth.camera.image)
    for key in ("cam_K", "cam_RT", "lidar_R", "lidar_T"):
        assert np.allclose(getattr(frame.calib, key), getattr(sim.calib, key), atol=1e-12)
    veh = frame.points()
    assert np.allclose(veh[:, :3], truth.lidar.points_raw[:, :3] @ sim.calib.lidar_R.T, atol=1e-4)
    from wild_drive.data.orad3d import read_bin, read_pcd

    assert np.allclose(read_pcd(frame.paths["lidar_car_pcd"])[:, :3], veh[:, :3], atol=1e-3)
    assert np.allclose(read_bin(frame.paths["lidar_car_bin"]), veh, atol=1e-5)
    assert frame.labels()["weather"] == spec.weather
    path = frame.local_path()
    assert set(path) >= {"trajectory_ins", "trajectory_ins_past", "trajectory_hmi", "trajectory_hmi_past"}
    assert frame.scene_text().startswith("1.Weather:")


def test_image_and_intrinsics_scaled_from_orad3d(world):
    ds = ORAD3D(world)
    frame = ds.sequences("testing")[0].frame(ds.sequences("testing")[0].timestamps[0])
    h, w = frame.image().shape[:2]
    K = frame.calib.cam_K
    assert K[0, 0] == pytest.approx(1487.752825 * w / 1280) and K[1, 1] == pytest.approx(1471.063437 * h / 720)
