"""``benchmarks/device_check.py --tiny``: the GPU check runs end to end on a CPU and writes its JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("camera_encoder", "lidar_encoder", "bridge", "llm_prefill", "llm_decode", "planner", "total")


@pytest.mark.slow  # stand-in weights at a toy shape, two training steps and a predict per size
def test_the_device_check_writes_every_number_at_the_tiny_size(pytestconfig, tmp_path):
    out = tmp_path / "check.json"
    env = {
        **os.environ,
        "WANDB_MODE": "offline",
        "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT / "src"), os.environ.get("PYTHONPATH")))),
    }
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "device_check.py"),
            "--tiny",
            "--out",
            str(out),
            "--cache",
            str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer")),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    report = json.loads(out.read_text())
    assert {"machine", "device", "tiny", "gemm_tflops", "paper_s_per_sample", "sizes", "skipped", "tiny_suite"} <= set(
        report
    )
    assert report["tiny"] is True and report["gemm_tflops"]["fp32"] > 0
    assert set(report["sizes"]) == {"0_5b", "3b"}
    for size, row in report["sizes"].items():
        train = row["train"]
        assert train["steps_per_s"] > 0 and train["peak_memory_gib"] > 0 and train["trainable_params"] > 0, size
        assert all(row["inference"]["bf16"][stage] > 0 for stage in STAGES if stage != "planner"), size
        assert row["inference"]["bf16"]["planner"] >= 0
        assert "nf4" in row["inference"] or any(s.startswith(f"{size} nf4:") for s in report["skipped"]), size
    assert report["tiny_suite"]["train"]["steps_per_s"] > 0
