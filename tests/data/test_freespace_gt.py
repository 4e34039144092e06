"""``gt_image/<ts>_fillcolor.png``, the free-space ground truth: the colours, the synthetic writer, the
reader's faults, and its way through the dataset, ``collate`` and ``mirror``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from PIL import Image

from wild_drive.data.orad3d import ORAD3D, ImageError, LayoutError
from wild_drive.data.orad3d.freespace import NON_ROAD, ROAD, SKY, fillcolor, road_mask

SHORT = {"duration_s": 0.3, "write_pcd": False, "write_car_bin": False, "write_dense_depth": False}  # 3 frames, ~1 s


# ----------------------------------------------------------------------------------------- colours
def test_road_mask_reads_both_road_conventions():
    rgb = np.array(
        [[[255, 255, 255], [255, 0, 255], [0, 0, 0], [128, 128, 128], [0, 0, 200], [0, 0, 201]]], dtype=np.uint8
    )
    # white (here) and magenta (SNE-RoadSeg) are road; black, the grey sky and blue 200 (the threshold) are not
    assert road_mask(rgb).tolist() == [[True, True, False, False, False, True]]
    assert road_mask(rgb).dtype == bool


def test_fillcolor_round_trips_through_road_mask():
    classes = np.random.default_rng(0).integers(0, 3, (7, 11))
    rgb = fillcolor(classes)
    assert rgb.shape == (7, 11, 3) and rgb.dtype == np.uint8
    assert np.array_equal(road_mask(rgb), classes == ROAD)
    assert {tuple(c) for c in rgb[classes == SKY]} == {(128, 128, 128)}
    assert {tuple(c) for c in rgb[classes == NON_ROAD]} == {(0, 0, 0)}


# ------------------------------------------------------------------------------ the synthetic writer
@pytest.fixture(scope="module")
def short_world(tmp_path_factory) -> tuple[Path, object]:
    """One 3-frame training sequence written by the real writer (default ``write_gt_image``); (root, cfg)."""
    from wild_drive.synth import sequence_specs
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.writer import write_sequence

    cfg = load_config("tiny", **SHORT)
    assert cfg.world.write_gt_image is True  # on by default (conf/synth.yaml)
    root = tmp_path_factory.mktemp("freespace_world")
    write_sequence(sequence_specs(cfg, 0)[0], cfg.world, root)
    return root, cfg


def test_every_frame_of_the_tiny_world_has_a_mask(tiny_world):
    ds = ORAD3D(tiny_world)
    for split in ds.splits:
        for seq in ds.sequences(split):
            names = sorted(p.name for p in (seq.path / "gt_image").iterdir())
            assert names == [f"{ts}_fillcolor.png" for ts in seq.timestamps], seq
            frame = seq.frame(seq.timestamps[-1])
            assert frame.paths["gt_image"].name == f"{frame.timestamp}_fillcolor.png"


def test_written_mask_is_the_cameras_road(short_world):
    from wild_drive.synth import sequence_specs
    from wild_drive.synth.world import build_sequence, render_frame

    root, cfg = short_world
    spec = sequence_specs(cfg, 0)[0]
    sim = build_sequence(spec, cfg.world)
    seq = ORAD3D(root).sequences("training")[0]
    assert seq.timestamps == [int(sim.stamps[k]) for k in sim.frame_ticks]
    for tick in sim.frame_ticks:
        truth = render_frame(sim, int(tick), cfg.world).camera
        frame = seq.frame(int(sim.stamps[tick]))
        mask = frame.freespace()
        assert mask.dtype == bool and mask.shape == truth.image.shape[:2] == (
            cfg.world.image_height,
            cfg.world.image_width,
        )
        assert np.array_equal(mask, truth.surface == ROAD)
        stored = np.asarray(Image.open(frame.paths["gt_image"]).convert("RGB"))
        assert np.array_equal(stored, fillcolor(truth.surface))  # lossless: sky and non-road kept apart too
        # what the classes mean: sky where the ray meets nothing, obstacles are never road
        assert np.array_equal(truth.surface == SKY, truth.depth == 0)
        assert (truth.obstacle >= 0).any() and not mask[truth.obstacle >= 0].any()
        # the scene: sky or off-track ground along the top row, the track under the ego vehicle
        assert set(np.unique(truth.surface[0]).tolist()) <= {SKY, NON_ROAD} and (truth.surface[0] == SKY).any()
        assert not mask[0].any()
        h, w = mask.shape
        assert mask[-1, w // 2 - 4 : w // 2 + 4].all()
        assert 0.05 < mask.mean() < 0.6


def test_lidar_points_in_road_pixels_lie_on_the_ground(short_world):
    root, _ = short_world
    seq = ORAD3D(root).sequences("training")[0]
    frame = seq.frame(seq.timestamps[0])
    points = frame.points()
    uv, _, valid = frame.project(points[:, :3])
    mask = frame.freespace()
    cols, rows = np.floor(uv[valid]).astype(int).T
    on_road = mask[rows, cols]
    assert on_road.sum() > 100 and (~on_road).sum() > 100
    z_road, z_other = points[valid][on_road, 2], points[valid][~on_road, 2]
    assert np.percentile(z_road, 95) - np.percentile(z_road, 5) < 1.0  # a surface, not obstacles
    assert np.median(z_road) < np.median(z_other)


def test_writer_skips_masks_when_disabled(tmp_path):
    from wild_drive.synth import sequence_specs
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.writer import write_sequence

    cfg = load_config("tiny", **SHORT, write_gt_image=False)
    write_sequence(sequence_specs(cfg, 0)[0], cfg.world, tmp_path)
    seq = ORAD3D(tmp_path).sequences("training")[0]
    assert not (seq.path / "gt_image").exists()
    assert all(seq.frame(ts).freespace() is None for ts in seq.timestamps)


# ----------------------------------------------------------------------------------- reader faults
@pytest.fixture
def seq_copy(short_world, tmp_path) -> Path:
    """A writable copy of the short sequence (its own root)."""
    root, _ = short_world
    src = next((root / "training").iterdir())
    dst = tmp_path / "training" / src.name
    shutil.copytree(src, dst)
    return dst


def _frames(seq_dir: Path):
    seq = ORAD3D(seq_dir.parents[1]).sequences("training")[0]  # a fresh reader: the file index is cached per sequence
    return [seq.frame(ts) for ts in seq.timestamps]


def test_truncated_mask_is_an_image_error_naming_the_file(seq_copy):
    path = sorted((seq_copy / "gt_image").iterdir())[1]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    frames = _frames(seq_copy)
    with pytest.raises(ImageError, match=path.name) as info:
        frames[1].freespace()
    assert info.value.path == path
    assert frames[0].freespace().any()  # the other frames still read


def test_garbage_mask_is_an_image_error_naming_the_file(seq_copy):
    path = sorted((seq_copy / "gt_image").iterdir())[0]
    path.write_bytes(b"not a png at all")
    with pytest.raises(ImageError, match=path.name):
        _frames(seq_copy)[0].freespace()


def test_mask_of_another_size_is_an_image_error(seq_copy):
    path = sorted((seq_copy / "gt_image").iterdir())[0]
    Image.fromarray(fillcolor(np.ones((36, 64), dtype=np.int64))).save(path)
    with pytest.raises(ImageError, match=rf"{path.name}.*64x36.*128x72"):
        _frames(seq_copy)[0].freespace()


def test_frame_without_mask_reads_none(seq_copy):
    path = sorted((seq_copy / "gt_image").iterdir())[1]
    path.unlink()
    frames = _frames(seq_copy)
    assert frames[1].freespace() is None and "gt_image" not in frames[1].paths
    assert frames[0].freespace() is not None and frames[2].freespace() is not None
    shutil.rmtree(seq_copy / "gt_image")
    assert all(f.freespace() is None for f in _frames(seq_copy))


def test_mask_named_without_a_timestamp_is_a_layout_error(seq_copy):
    bad = seq_copy / "gt_image" / "left_fillcolor.png"
    shutil.copy(sorted((seq_copy / "gt_image").iterdir())[0], bad)
    with pytest.raises(LayoutError, match="left_fillcolor.png.*not a millisecond timestamp"):
        _frames(seq_copy)[0].freespace()


# ---------------------------------------------------------------------- dataset, collate, mirror
@pytest.fixture
def three_records(tiny_orc2p, tmp_path) -> tuple[Path, Path, list[dict]]:
    """A manifest of three training records of one sequence, over a writable copy of that sequence."""
    from wild_drive.data.dataset import manifest_root, read_manifest

    manifest = tiny_orc2p / "orc2p" / "training.jsonl"
    records = read_manifest(manifest)
    name = records[0]["sequence"]
    records = [r for r in records if r["sequence"] == name][:3]
    assert len(records) == 3
    root = tmp_path / "root"
    shutil.copytree(
        manifest_root(manifest) / "training" / name,
        root / "training" / name,
        ignore=shutil.ignore_patterns("lidar_data_car_cord*", "dense_depth"),
    )
    out = tmp_path / "three.jsonl"
    out.write_text("".join(json.dumps(r) + "\n" for r in records))
    return out, root, records


def test_masks_are_read_only_when_asked(three_records):
    """Without ``freespace=True`` the dataset leaves gt_image alone: no mask, and a corrupt one is not opened."""
    from wild_drive.data.dataset import ORC2PDataset

    manifest, root, records = three_records
    path = root / "training" / records[0]["sequence"] / "gt_image" / f"{records[0]['timestamp']}_fillcolor.png"
    path.write_bytes(b"not a png")
    assert ORC2PDataset(manifest, root=root)[0]["freespace"] is None
    with pytest.raises(ImageError, match=path.name):
        ORC2PDataset(manifest, root=root, freespace=True)[0]


def test_training_reads_masks_only_for_a_freespace_head(monkeypatch, tmp_path):
    """``train`` asks the datamodule for masks in phase 1 of a run with ``freespace_head``, never otherwise."""
    from omegaconf import OmegaConf

    from wild_drive.training import datamodule, run

    seen = []

    class Stop(Exception):
        pass

    def record(self, *args, **kwargs):
        seen.append(kwargs.get("freespace"))
        raise Stop

    monkeypatch.setattr(datamodule.ORC2PDataModule, "__init__", record)
    base = {"data": {"manifest_dir": str(tmp_path)}, "seed": 0, "phase": {"settings": {"phase1": {}, "phase2": {}}}}
    for head, phase in ((None, 1), ({"name": "cells"}, 1), ({"name": "cells"}, 2)):
        with pytest.raises(Stop):
            run.run_phase(OmegaConf.create({**base, "freespace_head": head}), phase, tmp_path, None)
    assert seen == [False, True, False]


def test_collate_marks_the_samples_without_a_mask(three_records):
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset

    manifest, root, records = three_records
    (root / "training" / records[1]["sequence"] / "gt_image" / f"{records[1]['timestamp']}_fillcolor.png").unlink()
    dataset = ORC2PDataset(manifest, root=root, freespace=True)
    samples = [dataset[i] for i in range(3)]
    assert samples[1]["freespace"] is None
    expected = dataset.frame(records[0]).freespace()
    assert samples[0]["freespace"].dtype == torch.float32 and torch.equal(
        samples[0]["freespace"], torch.from_numpy(expected).float()
    )
    batch = collate(samples)
    assert batch.extras["freespace_present"].tolist() == [True, False, True]
    assert batch.extras["freespace_present"].dtype == torch.bool
    assert batch.extras["freespace"].shape == (3, *batch.image.shape[-2:])
    assert torch.equal(batch.extras["freespace"][0], samples[0]["freespace"])
    assert torch.equal(batch.extras["freespace"][2], samples[2]["freespace"])
    assert not batch.extras["freespace"][1].any()
    # no sample with a mask: no extra at all (the head then has no loss)
    unmasked = collate([samples[1], samples[1]])
    assert "freespace" not in unmasked.extras and "freespace_present" not in unmasked.extras


@pytest.mark.parametrize("size", [(36, 64), (30, 50)])
def test_resized_mask_is_the_road_fraction_per_pixel(three_records, size):
    from wild_drive.data.dataset import ORC2PDataset

    manifest, root, records = three_records
    full = torch.from_numpy(
        ORC2PDataset(manifest, root=root, freespace=True).frame(records[0]).freespace()
    ).float()  # (72, 128)
    sample = ORC2PDataset(manifest, root=root, image_size=size, freespace=True)[0]
    fraction = sample["freespace"]
    assert fraction.shape == sample["image"].shape[-2:] == size
    assert fraction.min() >= 0 and fraction.max() <= 1
    assert ((fraction > 0) & (fraction < 1)).any()  # the track's edges are partly road
    assert torch.allclose(fraction, F.interpolate(full[None, None], size=size, mode="area")[0, 0])
    if size == (36, 64):  # an exact 2 x 2 average: the road area is kept
        assert torch.allclose(fraction, full.reshape(36, 2, 64, 2).mean((1, 3)))
        assert fraction.mean().item() == pytest.approx(full.mean().item(), abs=1e-6)


def test_mirror_flips_the_mask_with_the_image(tiny_orc2p):
    from wild_drive.data.augment.mirror import Mirror
    from wild_drive.data.dataset import ORC2PDataset

    sample = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl", freespace=True)[0]
    mask = sample["freespace"]
    assert mask is not None and not torch.equal(mask, mask.flip(-1))  # asymmetric, so the flip shows
    out = Mirror(p=1.0)(sample, seed=0)
    assert torch.equal(out["freespace"], mask.flip(-1)) and torch.equal(out["image"], sample["image"].flip(-1))
    assert torch.equal(sample["freespace"], mask)  # the input is left as it was
    without = Mirror(p=1.0)({**sample, "freespace": None}, seed=0)
    assert without["freespace"] is None
