"""The bad-input suite: one test per class of fault, each an error naming the file (and line / field) and the fault,
or a counted skip where the step is a batch over many frames. The reader's classes that predate it live in
``tests/data/test_orad3d_reader.py``; ``docs/reliability.md`` tables them all."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from wild_drive.data.orad3d import ORAD3D, PointCloudError, PoseError, write_bin
from wild_drive.fingerprint import StaleOutputError

TS = ("1623721491895", "1623721491991")


# ------------------------------------------------------------------------------------------------ the reader
@pytest.fixture
def seq_dir(tmp_path, orfd_sample) -> Path:
    """Two real ORFD frames (calibration, image) with a 100-point LiDAR scan each and their poses."""
    seq = tmp_path / "training" / "y0613_1242"
    for sub in ("calib", "image_data", "lidar_data"):
        (seq / sub).mkdir(parents=True)
    points = np.random.default_rng(0).normal(0, 5, (100, 5)).astype(np.float32)
    for ts in TS:
        shutil.copy(orfd_sample / "calib" / f"{ts}.txt", seq / "calib")
        shutil.copy(orfd_sample / "image_data" / f"{ts}.png", seq / "image_data")
        write_bin(seq / "lidar_data" / f"{ts}.bin", points)
    (seq / "poses.txt").write_text(f"{TS[0]},0,0,0,0,0,0\n{TS[1]},0,0.4,0,0,0,1\n")
    return seq


def _sequence(seq_dir: Path):
    return ORAD3D(seq_dir.parents[1]).sequences("training")[0]


def test_poses_with_a_corrupt_first_line_are_an_error_not_a_header(seq_dir):
    path = seq_dir / "poses.txt"
    path.write_text(f"x{TS[0]},0,0,0,0,0,0\n{TS[1]},0,0.4,0,0,0,1\n")  # one byte of garbage before the first stamp
    with pytest.raises(PoseError, match="line 1 holds a value that is not a number") as info:
        _sequence(seq_dir).poses()
    assert str(path) in str(info.value)
    path.write_text(f"timestamp,x,y,z,roll,pitch,yaw\n{TS[0]},0,0,0,0,0,0\n{TS[1]},0,0.4,0,0,0,1\n")
    assert len(_sequence(seq_dir).poses()) == 2  # a header of seven names is still a header


def test_a_scan_cut_on_a_record_boundary_is_truncated_not_a_smaller_cloud(seq_dir):
    path = seq_dir / "lidar_data" / f"{TS[1]}.bin"
    path.write_bytes(path.read_bytes()[: 20 * 30])  # 30 of its 100 points: a whole number of 20-byte records
    with pytest.raises(PointCloudError, match="truncated: 30 points") as info:
        _sequence(seq_dir).frame(int(TS[1])).points()
    assert str(path) in str(info.value)


def test_coordinates_of_1e30_are_not_lidar_returns(seq_dir):
    path = seq_dir / "lidar_data" / f"{TS[0]}.bin"
    points = np.random.default_rng(1).normal(0, 5, (100, 5)).astype(np.float32)
    points[7, 1] = 1e30
    write_bin(path, points)
    with pytest.raises(PointCloudError, match=r"1 points have a coordinate beyond 1000 m \(first at index 7") as info:
        _sequence(seq_dir).frame(int(TS[0])).points()
    assert str(path) in str(info.value)


# ------------------------------------------------------------------------------------------------ the builder
@pytest.fixture(scope="module")
def broken_build(tiny_world, tmp_path_factory):
    """One training sequence of the tiny world with a truncated PNG and a 320x180 image, built with the default
    ``check_image`` into a folder left by another build (a stale validation manifest and anchors), with overwrite."""
    from wild_drive import fingerprint
    from wild_drive.build.pipeline import build_benchmark

    tmp = tmp_path_factory.mktemp("broken_build")
    name = sorted(p.name for p in (tiny_world / "training").iterdir())[0]
    seq = tmp / "root" / "training" / name
    shutil.copytree(tiny_world / "training" / name, seq)
    images = sorted((seq / "image_data").glob("*.png"))
    truncated, small = images[3], images[5]
    truncated.write_bytes(truncated.read_bytes()[: len(truncated.read_bytes()) // 2])
    from PIL import Image

    Image.new("RGB", (320, 180)).save(small)
    out = tmp / "out"
    out.mkdir()
    fingerprint.write(out, fingerprint.make("build", {"action_k": 3}))
    (out / "validation.jsonl").write_text("{}\n")
    np.save(out / "anchors.npy", np.zeros((2, 4, 2)))
    with pytest.raises(StaleOutputError, match=r"config\.action_k: 3 -> 16") as refused:
        build_benchmark(tmp / "root", out, poses="file", progress=False, log=lambda *a: None)
    meta = build_benchmark(tmp / "root", out, poses="file", progress=False, overwrite=True, log=lambda *a: None)
    return meta, out, truncated, small, str(refused.value)


def test_a_truncated_png_is_a_counted_skip_naming_the_file(broken_build):
    meta, _, truncated, _, _ = broken_build
    assert meta["skipped"]["ImageError in image_data/"] == 2 and meta["skipped_total"] == 2
    (example,) = [e for e in meta["skipped_examples"] if str(truncated) in e]
    assert "truncated" in example


def test_an_image_of_another_size_is_a_counted_skip_naming_the_file(broken_build):
    meta, out, _, small, _ = broken_build
    (example,) = [e for e in meta["skipped_examples"] if str(small) in e]
    assert "320x180" in example
    stamps = {json.loads(line)["timestamp"] for line in (out / "training.jsonl").read_text().splitlines()}
    assert int(small.stem) not in stamps


def test_a_benchmark_of_other_options_is_refused_then_replaced_without_stale_files(broken_build):
    _, out, _, _, refused = broken_build
    assert str(out) in refused and "overwrite=true" in refused
    assert not (out / "validation.jsonl").exists()  # not rebuilt (no such split): removed, not left stale
    assert (out / "anchors.npy").is_file() and np.load(out / "anchors.npy").shape[1:] == (4, 2)
    assert json.loads((out / "fingerprint.json").read_text())["config"]["action_k"] == 16


# ------------------------------------------------------------------------------------------------ manifests
@pytest.fixture
def manifest(tiny_orc2p, tmp_path):
    """A copy of the tiny benchmark's testing manifest and metadata: ``edit(fn)`` rewrites its first record."""
    src = tiny_orc2p / "orc2p"
    dst = tmp_path / "orc2p"
    dst.mkdir()
    shutil.copy(src / "metadata.json", dst)
    shutil.copy(src / "testing.jsonl", dst)
    path = dst / "testing.jsonl"

    def edit(fn):
        lines = path.read_text().splitlines()
        record = json.loads(lines[1])
        fn(record)
        lines[1] = json.dumps(record)
        path.write_text("\n".join(lines) + "\n")
        return path

    return edit


def _open(path):
    from wild_drive.data.dataset import ORC2PDataset

    return ORC2PDataset(path)


@pytest.mark.parametrize(
    "fault, edit, message",
    [
        ("missing field", lambda r: r.pop("waypoints"), "field 'waypoints' is missing"),
        ("unknown action", lambda r: r.update(action="fly"), "field 'action' is 'fly', expected one of"),
        (
            "three waypoints",
            lambda r: r.update(waypoints=r["waypoints"][:3]),
            "field 'waypoints' is .* expected 4 \\[x, y\\] pairs",
        ),
        (
            "out-of-vocabulary label",
            lambda r: r["labels"].update(weather="hail"),
            "field 'labels.weather' is 'hail', not in its vocabulary",
        ),
    ],
)
def test_a_bad_manifest_record_names_the_file_line_and_field(manifest, fault, edit, message):
    from wild_drive.data.manifest_check import ManifestError

    path = manifest(edit)
    with pytest.raises(ManifestError, match=message) as info:
        _open(path)
    assert f"{path}:2:" in str(info.value), fault


def test_a_truncated_metadata_json_is_named(manifest):
    path = manifest(lambda r: None)
    meta = path.parent / "metadata.json"
    meta.write_text(meta.read_text()[:200])
    with pytest.raises(ValueError, match="unreadable JSON") as info:
        _open(path)
    assert str(meta) in str(info.value)


def test_a_moved_root_is_named_with_the_manifest(manifest, tmp_path):
    path = manifest(lambda r: None)
    meta = json.loads((path.parent / "metadata.json").read_text())
    meta["root"] = str(tmp_path / "moved")
    (path.parent / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(FileNotFoundError, match="moved or deleted") as info:
        _open(path)
    assert str(path) in str(info.value) and str(tmp_path / "moved") in str(info.value)


# ------------------------------------------------------------------------------------------------ checkpoints
def _torch_file(path: Path, obj) -> Path:
    torch.save(obj, path)
    return path


class _Pickled:
    pass


@pytest.mark.parametrize(
    "fault, make, message",
    [
        ("not a checkpoint", lambda p: (p.write_bytes(b"not a checkpoint at all"), p)[1], "not a PyTorch checkpoint"),
        (
            "truncated",
            lambda p: (
                _torch_file(p, {"state_dict": {"w": torch.zeros(64, 64)}}),
                p.write_bytes(p.read_bytes()[:3000]),
            )[0],
            "not a readable checkpoint",
        ),
        (
            "another module's",
            lambda p: _torch_file(p, {"state_dict": {}, "hyper_parameters": {"lr": 0.1, "hidden": 8}}),
            "not a wild-drive checkpoint",
        ),
        (
            "pickled objects",
            lambda p: _torch_file(p, {"state_dict": {}, "extra": _Pickled()}),
            "objects beyond plain data",
        ),
    ],
)
def test_a_file_that_is_not_a_wild_drive_checkpoint_is_refused(tmp_path, fault, make, message):
    from wild_drive.training.checkpoint import CheckpointError, load_checkpoint

    path = make(tmp_path / "model.ckpt")
    with pytest.raises(CheckpointError, match=message) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value), fault


def _eval_cfg(*overrides: str):
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("eval", overrides=["paths.data_dir=/nonexistent", "output_file=/nonexistent/m.json", *overrides])


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["corruption=haze", "severity=abc"], "severity='abc' is not an integer"),
        (["corruption=haze", "severity=9"], "severity=9 is out of range"),
        (["corruption=hailstorm"], "unknown corruption 'hailstorm'.*haze"),
        (["bridge_tokens=mixed"], "bridge_tokens='mixed'"),
        (["decoding=beam"], "decoding='beam'.*structured"),
        (["quantize=int4"], "quantize='int4'.*int8"),
    ],
)
def test_bad_eval_options_fail_before_the_checkpoint_loads(tmp_path, overrides, message):
    from wild_drive.registry import RegistryError
    from wild_drive.training.evaluate import evaluate

    garbage = tmp_path / "x.ckpt"
    garbage.write_bytes(b"garbage")  # loading it would be a CheckpointError: the option's error comes first
    with pytest.raises((ValueError, RegistryError), match=message):
        evaluate(_eval_cfg(f"ckpt={garbage}", *overrides))


def test_an_eval_data_option_that_contradicts_the_checkpoint_is_refused():
    from wild_drive.training.evaluate import checkpoint_data

    checkpoint = {"wild_drive": {"format": 1, "data": {"image_size": [72, 128], "max_points": None}}}
    assert checkpoint_data(_eval_cfg("ckpt=c.ckpt"), checkpoint)["image_size"] == [72, 128]  # taken from the checkpoint
    with pytest.raises(
        ValueError, match=r"data.image_size=\[36, 64\] but the checkpoint c.ckpt was trained with \[72, 128\]"
    ):
        checkpoint_data(_eval_cfg("ckpt=c.ckpt", "data.image_size=[36,64]"), checkpoint)


# ------------------------------------------------------------------------------------------------ configs
def test_a_typed_config_value_fails_at_composition(smoke_config):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException) as info:
        smoke_config("data.batch_size=abc")
    chain = f"{info.value} {info.value.__cause__}"
    assert "data.batch_size=abc" in chain and "Integer" in chain


def test_an_unknown_group_option_lists_the_known_ones(smoke_config):
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match="bridge") as info:
        smoke_config("bridge=moroformr")
    assert "moroformer" in str(info.value)


# ------------------------------------------------------------------------------------------------ run folders
def _train_cfg(smoke_config, run: Path, *overrides: str):
    cfg = smoke_config(*overrides)
    OmegaConf.set_struct(cfg, False)
    cfg.paths.output_dir = str(run)
    return cfg


def test_resuming_a_folder_that_holds_no_run_is_an_error_naming_it(smoke_config, tmp_path):
    from wild_drive.training.run_folder import claim_run_folder

    run = tmp_path / "mistyped"
    with pytest.raises(StaleOutputError, match="ckpt_path=last but .* holds no run to resume") as info:
        claim_run_folder(_train_cfg(smoke_config, run, "ckpt_path=last"), run)
    assert str(run) in str(info.value) and not run.exists()  # nothing written there
    claim_run_folder(_train_cfg(smoke_config, run, "ckpt_path=auto"), run)  # auto: a new run starts there
    assert (run / "fingerprint.json").is_file()


def test_a_new_run_over_a_started_one_is_refused_with_how_to_resume(smoke_config, tmp_path):
    from wild_drive.training.run_folder import claim_run_folder

    run = tmp_path / "run"
    claim_run_folder(_train_cfg(smoke_config, run), run)  # new: fingerprinted
    (run / "phase1").mkdir()
    (run / "phase1" / "done.json").write_text(json.dumps({"best": "x", "metrics": {}}))
    with pytest.raises(StaleOutputError, match="already holds this run .*pass ckpt_path=last to resume it"):
        claim_run_folder(_train_cfg(smoke_config, run), run)
    claim_run_folder(_train_cfg(smoke_config, run, "ckpt_path=last"), run)  # resuming it is fine


@pytest.mark.parametrize(
    "override, key",
    [("seed=1", "config.seed: 0 -> 1"), ("bridge=qformer_tiny", "config.bridge.name: 'moroformer' -> 'qformer'")],
)
def test_a_run_folder_of_another_config_is_refused_with_the_difference(smoke_config, tmp_path, override, key):
    from wild_drive.training.run_folder import claim_run_folder

    run = tmp_path / "run"
    claim_run_folder(_train_cfg(smoke_config, run), run)
    with pytest.raises(StaleOutputError, match="holds a run of another configuration") as info:
        claim_run_folder(_train_cfg(smoke_config, run, override, "ckpt_path=last"), run)
    assert key in str(info.value)


# ------------------------------------------------------------------------------------------------ synth
def test_a_world_is_not_merged_into_another(tmp_path):
    from wild_drive import fingerprint
    from wild_drive.synth import generate, world_fingerprint
    from wild_drive.synth.presets import load_config

    cfg = load_config("tiny", progress=False)
    out = tmp_path / "world"
    out.mkdir()
    fingerprint.write(out, world_fingerprint(cfg, seed=0))
    (out / "world.json").write_text("{}")
    with pytest.raises(StaleOutputError, match=r"synthetic world made otherwise \(config\.seed: 0 -> 1\)"):
        generate(cfg, out, seed=1)
    assert sorted(p.name for p in out.iterdir()) == ["fingerprint.json", "world.json"]  # nothing written


def test_a_folder_with_a_world_but_no_fingerprint_is_refused(tmp_path):
    from wild_drive.synth import generate
    from wild_drive.synth.presets import load_config

    out = tmp_path / "world"
    (out / "training").mkdir(parents=True)
    with pytest.raises(StaleOutputError, match="holds files but no fingerprint.json"):
        generate(load_config("tiny", progress=False), out, seed=0)


def test_an_unreadable_fingerprint_is_named(tmp_path):
    from wild_drive import fingerprint

    (tmp_path / "fingerprint.json").write_text('{"step": "bu')
    with pytest.raises(StaleOutputError, match="unreadable fingerprint") as info:
        fingerprint.claim(tmp_path, fingerprint.make("build", {}), what="a benchmark")
    assert str(tmp_path / "fingerprint.json") in str(info.value)
