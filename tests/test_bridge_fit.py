"""Smoke test of ``benchmarks/bridge_fit.py``: it reads a checkpoint's encoders and prints every reader's per-slot
accuracy on both splits beside the majority class."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.slow
BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "bridge_fit.py"


def test_bridge_fit_prints_each_readers_slots(tiny_orc2p, tmp_path, monkeypatch, capsys):
    from hydra import compose, initialize_config_dir

    from wild_drive.batch import SLOTS
    from wild_drive.config import config_dir
    from wild_drive.training.run import build_phase

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=wild_drive_tiny", f"paths.data_dir={tiny_orc2p}"])
    module = build_phase(cfg, 1)[0]
    ckpt = tmp_path / "encoders.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, ckpt)
    monkeypatch.syspath_prepend(str(BENCHMARK.parent))
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "bridge_fit.py",
            "--ckpt",
            str(ckpt),
            "--data-dir",
            str(tiny_orc2p),
            "--steps",
            "2",
            "--readers",
            "probe",
            "qformer_tiny",
            "moroformer_tiny@expert_layers=1",
        ],
    )
    runpy.run_path(str(BENCHMARK), run_name="__main__")
    out = capsys.readouterr().out
    for split in ("training", "testing"):
        table = out.split(f"\n{split} split, slot accuracy")[1].splitlines()[1 : len(SLOTS) + 3]
        assert table[0].split() == [
            "slot",
            "majority",
            "probe",
            "qformer_tiny",
            "moroformer_tiny@expert_layers=1/stacked",
            "moroformer_tiny@expert_layers=1",
        ]  # MoRo-Former read stacked, then routed
        assert [row.split()[0] for row in table[1:]] == [*SLOTS, "mean"]
        assert all(0.0 <= float(v) <= 100.0 for row in table[1:] for v in row.split()[1:])
