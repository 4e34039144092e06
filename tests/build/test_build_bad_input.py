"""A root with broken frames is built with those frames skipped and counted by reason."""

from __future__ import annotations

import json

import pytest

from _build_world import copy_world, first_sequence
from wild_drive.build.pipeline import build_benchmark


@pytest.fixture()
def broken_root(tiny_world, tmp_path):
    root = copy_world(tiny_world, tmp_path / "root", {"training": None, "testing": None})
    seq = root / "training" / first_sequence(root, "training")
    bins = sorted((seq / "lidar_data").glob("*.bin"))
    bins[4].write_bytes(bins[4].read_bytes()[:-7])  # truncated: not a whole number of float32 x5 records
    labels = sorted((seq / "labels").glob("*.json"))
    labels[10].write_text("{not json", encoding="utf-8")
    return root, seq.name, int(bins[4].stem), int(labels[10].stem)


def test_broken_frames_are_skipped_and_counted(broken_root, tmp_path, capsys):
    root, seq, bad_lidar, bad_label = broken_root
    out = tmp_path / "out"
    meta = build_benchmark(root, out, poses="file", progress=False)
    assert meta["skipped"] == {"PointCloudError in lidar_data/": 1, "AnnotationError in labels/": 1}
    assert meta["skipped_total"] == 2
    assert any(str(bad_lidar) in e for e in meta["skipped_examples"])
    stamps = [json.loads(line)["timestamp"] for line in (out / "training.jsonl").read_text().splitlines()]
    assert bad_lidar not in stamps and bad_label not in stamps
    frames = sum(
        len(list((root / "training" / s / "image_data").iterdir()))
        for s in [p.name for p in (root / "training").iterdir()]
    )
    assert len(stamps) == frames - 2


def test_broken_scan_is_left_out_of_the_odometry(broken_root, tmp_path):
    root, seq, bad_lidar, _ = broken_root
    meta = build_benchmark(root, tmp_path / "out", poses="kiss_icp", splits=["training"], progress=False)
    assert meta["skipped"]["PointCloudError in lidar_data/"] == 1
    scans = len(list((root / "training" / seq / "lidar_data").glob("*.bin")))
    assert meta["ate"][f"training/{seq}"]["frames"] == scans - 1  # one scan unreadable


def test_missing_split_is_a_clear_error(tiny_world, tmp_path):
    with pytest.raises(ValueError, match="validation"):
        build_benchmark(
            copy_world(tiny_world, tmp_path / "r", {"training": None}),
            tmp_path / "o",
            splits=["training", "validation"],
            progress=False,
        )
