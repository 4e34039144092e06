"""``python -m wild_drive.predict`` on OR-C2P samples, a raw synthetic sequence and the real ORFD frames (no LiDAR),
with a randomly initialised checkpoint of the smoke experiment's components."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from wild_drive.batch import SLOTS
from wild_drive.inference.timing import STAGES

pytestmark = pytest.mark.slow  # seconds each: a model load, a few frames, a figure per frame


@pytest.fixture(scope="module")
def random_ckpt(smoke_components, tmp_path_factory: pytest.TempPathFactory) -> Path:
    import lightning as L

    from wild_drive.training.module import WildDriveModule

    torch.manual_seed(0)
    module = WildDriveModule(components=smoke_components(), phase=2)
    path = tmp_path_factory.mktemp("ckpt") / "random.ckpt"
    torch.save(
        {
            "state_dict": module.state_dict(),
            "hyper_parameters": dict(module.hparams),
            "pytorch-lightning_version": L.__version__,
        },
        path,
    )
    return path


def predict(ckpt: Path, out_dir: Path, *overrides: str) -> list[dict]:
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir
    from wild_drive.inference.predict_run import run_predict

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("predict", overrides=[f"ckpt={ckpt}", f"out_dir={out_dir}", *overrides])
    run_predict(cfg)
    return [json.loads(line) for line in (out_dir / "predictions.jsonl").read_text().splitlines()]


def check_figures(records: list[dict], out_dir: Path) -> None:
    from PIL import Image

    for record in records:
        with Image.open(out_dir / f"{record['sequence']}_{record['timestamp']}.png") as image:
            assert image.size[0] > 800 and image.size[1] > 300


def test_orc2p_samples_get_captions_trajectories_routing_timings_and_figures(
    random_ckpt, tiny_orc2p, tmp_path, one_thread
):
    records = predict(random_ckpt, tmp_path, "input=testing", f"paths.data_dir={tiny_orc2p}", "limit=3", "batch_size=2")
    assert len(records) == 3
    for record in records:
        assert record["known"] and sorted(record["slots"]) == sorted(SLOTS) and None not in record["slots"].values()
        assert len(record["trajs"]) == len(record["mode_scores"]) and abs(sum(record["mode_scores"]) - 1) < 1e-5
        assert record["routing"] and set(record["seconds"]) == {*STAGES, "total"}
        assert record["seconds"]["total"] >= sum(record["seconds"][s] for s in STAGES) * 0.999
        assert record["labels"] and record["waypoints"]
    check_figures(records, tmp_path)


def test_a_raw_sequence_gives_a_figure_per_frame_and_a_gif(random_ckpt, tiny_world, tmp_path, one_thread):
    from PIL import Image

    sequence = sorted((tiny_world / "testing").iterdir())[0]
    records = predict(random_ckpt, tmp_path, f"input={sequence}", "limit=3", "decoding=speculative")
    assert [r["timestamp"] for r in records] == sorted(r["timestamp"] for r in records) and len(records) == 3
    assert all(not r["known"] and "labels" not in r and r["lidar_present"] for r in records)
    check_figures(records, tmp_path)
    with Image.open(tmp_path / f"{sequence.name}.gif") as gif:
        assert gif.n_frames == 3


def test_real_orfd_frames_without_lidar_run_camera_only(random_ckpt, orfd_sample, tmp_path, one_thread):
    frame = sorted((orfd_sample / "image_data").iterdir())[0]
    records = predict(random_ckpt, tmp_path, f"input={frame}", "image_size=[144,256]")
    assert len(records) == 1
    record = records[0]
    assert record["camera_present"] and not record["lidar_present"] and record["timestamp"] == int(frame.stem)
    check_figures(records, tmp_path)


def test_figures_redraws_each_docs_picture_from_a_checkpoint(random_ckpt, tiny_orc2p, tmp_path, capsys):
    """``make figures CKPT=...``: predict's figure of each picture's frame, under the picture's name."""
    from PIL import Image

    from wild_drive.figures import FIGURES, main

    assert main(["--ckpt", str(random_ckpt), "--data-dir", str(tiny_orc2p), "--out", str(tmp_path / "images")]) == 0
    assert sorted(p.name for p in (tmp_path / "images").iterdir()) == sorted(FIGURES)
    for name in FIGURES:
        with Image.open(tmp_path / "images" / name) as image:
            assert image.size[0] > 800 and image.size[1] > 300
    assert "wild_drive.predict" in capsys.readouterr().out  # the command it ran, printed


def test_an_input_that_is_neither_split_nor_folder_nor_frame_is_named(random_ckpt, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        predict(random_ckpt, tmp_path, f"input={tmp_path / 'nowhere'}")


def test_two_processes_predict_whole_sequences_and_rank_zero_writes_all_in_order(random_ckpt, tiny_orc2p, tmp_path):
    """``torchrun --nproc_per_node 2 -m wild_drive.predict``: each rank predicts whole sequences, rank 0 writes every
    record in the input's order, the same as one process writes."""
    import socket
    import subprocess
    import sys

    common = [
        f"ckpt={random_ckpt}",
        "input=training",
        f"paths.data_dir={tiny_orc2p}",
        "figures=false",
        "gif=false",
        "threads=1",
        "warmup=false",
    ]
    alone = predict(random_ckpt, tmp_path / "one", *common[1:])
    assert len({r["sequence"] for r in alone}) == 2  # both training sequences: each rank gets one
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "two"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nproc_per_node",
            "2",
            "--master_addr",
            "127.0.0.1",
            "--master_port",
            str(port),
            "-m",
            "wild_drive.predict",
            *common,
            f"out_dir={out}",
            f"hydra.run.dir={tmp_path / 'hydra'}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"{len(alone)} frames of orc2p training by 2 processes" in run.stdout
    both = [json.loads(line) for line in (out / "predictions.jsonl").read_text().splitlines()]
    assert [(r["sequence"], r["timestamp"]) for r in both] == [(r["sequence"], r["timestamp"]) for r in alone]
    assert [r["slots"] for r in both] == [r["slots"] for r in alone]
    for a, b in zip(alone, both):
        assert torch.allclose(torch.tensor(a["trajs"]), torch.tensor(b["trajs"]), atol=1e-4)
