"""The ORAD-3D reader on the real ORFD sample and on every kind of bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from wild_drive.data.orad3d import (
    ORAD3D,
    AnnotationError,
    CalibrationError,
    ImageError,
    LayoutError,
    ORAD3DError,
    PointCloudError,
    PoseError,
    TimestampError,
    write_bin,
)


@pytest.fixture
def seq_dir(tmp_path, orfd_sample) -> Path:
    """A two-frame sequence in a fresh root: the real frames' calib + image (``orfd_sample``, committed in
    ``tests/data/orfd-sample``), plus a LiDAR file each."""
    seq = tmp_path / "training" / "y0613_1242"
    for sub in ("calib", "image_data"):
        (seq / sub).mkdir(parents=True)
    for ts in ("1623721491895", "1623721491991"):
        shutil.copy(orfd_sample / "calib" / f"{ts}.txt", seq / "calib")
        shutil.copy(orfd_sample / "image_data" / f"{ts}.png", seq / "image_data")
    (seq / "lidar_data").mkdir()
    pts = np.random.default_rng(0).normal(0, 5, (100, 5)).astype(np.float32)
    for ts in ("1623721491895", "1623721491991"):
        write_bin(seq / "lidar_data" / f"{ts}.bin", pts)
    (seq / "poses.txt").write_text("1623721491895,0,0,0,0,0,0\n1623721491991,0,0.4,0,0,0,1\n")
    return seq


def _frame(seq_dir: Path, ts: int = 1623721491895):
    return ORAD3D(seq_dir.parents[1]).sequences("training")[0].frame(ts)


def test_real_calibration_and_depth_round_trip(orfd_sample):
    # The sample folder is a sequence, not a root: read it as one.
    from wild_drive.data.orad3d.dataset import Sequence

    seq = Sequence(orfd_sample, "training")
    frame = seq.frame(seq.timestamps[0])
    calib = frame.calib
    assert calib.cam_K[0, 0] == pytest.approx(1487.752825) and calib.cam_K[1, 2] == pytest.approx(376.483801)
    assert np.allclose(np.diag(calib.lidar_R), [-1, -1, 1], atol=0.02)  # ~180 deg about Z
    assert frame.image().shape == (720, 1280, 3)
    from PIL import Image

    depth = np.asarray(Image.open(frame.paths["dense_depth"]), dtype=np.float64) / 256.0
    v, u = np.nonzero(depth > 0)
    pick = np.random.default_rng(0).choice(len(u), 5000, replace=False)
    u, v = u[pick] + 0.0, v[pick] + 0.0
    z = depth[v.astype(int), u.astype(int)]
    K = calib.cam_K
    cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1)
    RT = calib.cam_RT
    vehicle = (cam - RT[:3, 3]) @ RT[:3, :3]  # inv(cam_RT)
    uv, d, valid = frame.project(vehicle)
    assert valid.all()
    assert np.abs(uv - np.stack([u, v], 1)).max() < 1e-6
    assert np.allclose(d, z)
    # The vehicle frame: Y forward, the road ~1.7 m below the origin just ahead of the vehicle.
    assert (vehicle[:, 1] > 0).all()
    road = vehicle[(vehicle[:, 1] < 12) & (np.abs(vehicle[:, 0]) < 2)]
    assert -2.0 < np.median(road[:, 2]) < -1.4


def test_good_sequence_reads(seq_dir):
    seq = ORAD3D(seq_dir.parents[1]).sequences("training")[0]
    assert seq.timestamps == [1623721491895, 1623721491991]
    poses = seq.poses()
    assert np.allclose(poses[1623721491991][:3, 3], [0, 0.4, 0])
    frame = seq.frame(1623721491895)
    raw, veh = frame.points_raw(), frame.points()
    assert np.allclose(veh[:, :3], raw[:, :3] @ frame.calib.lidar_R.T, atol=1e-4)
    assert frame.local_path() is None and frame.labels() is None and frame.scene_text() is None


@pytest.mark.parametrize(
    "payload, fault",
    [
        (b"\x00" * 22, "truncated"),
        (np.zeros(7, np.float32).tobytes(), "multiple of 5"),
        (np.array([[1, 2, np.nan, 4, 5]], np.float32).tobytes(), "NaN"),
        (np.array([[1, 2, np.inf, 4, 5]], np.float32).tobytes(), "NaN or inf"),
        (b"", "empty"),
    ],
)
def test_bad_point_clouds(seq_dir, payload, fault):
    path = seq_dir / "lidar_data" / "1623721491895.bin"
    path.write_bytes(payload)
    with pytest.raises(PointCloudError, match=fault) as info:
        _frame(seq_dir).points()
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "edit, fault",
    [
        (lambda t: "\n".join(line for line in t.splitlines() if not line.startswith("cam_K")), "missing key cam_K"),
        (lambda t: t.replace("cam_RT: 0.9990242442017794", "cam_RT: abc"), "not a number"),
        (lambda t: t.replace("lidar_R: -0.996479 ", "lidar_R: "), "8 values, expected 9"),
        (lambda t: t.replace("lidar_R: -0.996479", "lidar_R: 3.0"), "not a rotation"),
    ],
)
def test_bad_calibration(seq_dir, edit, fault):
    path = seq_dir / "calib" / "1623721491895.txt"
    path.write_text(edit(path.read_text()))
    with pytest.raises(CalibrationError, match=fault) as info:
        _frame(seq_dir).calib
    assert str(path) in str(info.value)


def test_image_of_unexpected_size(seq_dir):
    from PIL import Image

    path = seq_dir / "image_data" / "1623721491991.png"
    Image.new("RGB", (640, 360)).save(path)
    with pytest.raises(ImageError, match="640x360") as info:
        _frame(seq_dir, 1623721491991).image()
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "text, error, fault",
    [
        ("1623721491991,0,0,0,0,0,0\n1623721491895,0,0,0,0,0,0\n", TimestampError, "not increasing"),
        ("1623721491895,0,0,0,0,0,0\n1623721491895,0,0,0,0,0,0\n", TimestampError, "duplicate"),
        ("1623721491895,0,0,0,0,0,0\n", PoseError, "no pose for 1 frame"),
        ("1623721491895,0,0,0,0,0\n", PoseError, "6 fields"),
    ],
)
def test_bad_poses(seq_dir, text, error, fault):
    path = seq_dir / "poses.txt"
    path.write_text(text)
    with pytest.raises(error, match=fault) as info:
        ORAD3D(seq_dir.parents[1]).sequences("training")[0].poses()
    assert str(path) in str(info.value)


def test_duplicate_frame_timestamp(seq_dir):
    shutil.copy(seq_dir / "image_data" / "1623721491895.png", seq_dir / "image_data" / "1623721491895.jpg")
    with pytest.raises(TimestampError, match="duplicate timestamp"):
        ORAD3D(seq_dir.parents[1]).sequences("training")[0].timestamps


def test_unreadable_json(seq_dir):
    (seq_dir / "local_path").mkdir()
    path = seq_dir / "local_path" / "1623721491895.json"
    path.write_text("{not json")
    with pytest.raises(AnnotationError, match="unreadable JSON") as info:
        _frame(seq_dir).local_path()
    assert str(path) in str(info.value)


def test_layout_errors(tmp_path):
    with pytest.raises(LayoutError, match="no split folder"):
        ORAD3D(tmp_path)
    (tmp_path / "training" / "seq" / "image_data").mkdir(parents=True)
    (tmp_path / "training" / "seq" / "image_data" / "frame1.png").write_bytes(b"")
    with pytest.raises(LayoutError, match="not a millisecond timestamp"):
        ORAD3D(tmp_path).sequences("training")[0].timestamps
    assert issubclass(LayoutError, ORAD3DError)


def test_pose_tolerance_for_nearby_stamps(seq_dir):
    (seq_dir / "poses.txt").write_text("1623721491890,0,0,0,0,0,0\n1623721491995,0,1,0,0,0,0\n")
    poses = ORAD3D(seq_dir.parents[1]).sequences("training")[0].poses()
    assert np.allclose(poses[1623721491991][:3, 3], [0, 1, 0])  # nearest row, 4 ms away
