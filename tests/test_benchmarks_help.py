"""Every tool and diagnostic in ``benchmarks/`` imports against the current package and answers ``--help``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in (*BENCHMARKS.glob("*.py"), *BENCHMARKS.glob("diagnostics/*.py")) if p.name != "common.py")


def test_benchmarks_hold_the_expected_scripts():
    names = {p.relative_to(BENCHMARKS).as_posix() for p in SCRIPTS}
    assert {
        "bench_head_loss.py",
        "bench_perception.py",
        "bench_train_step.py",
        "bench_voxelnet.py",
        "bridge_fit.py",
        "diagnostics/oracle_probe.py",
        "diagnostics/head_reading.py",
    } <= names
    readme = (BENCHMARKS / "diagnostics" / "README.md").read_text()
    for script in (p for p in SCRIPTS if p.parent.name == "diagnostics"):  # every diagnostic has its README line
        assert f"`{script.name}`" in readme, script.name


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.relative_to(BENCHMARKS).as_posix())
def test_script_help(script):
    root = BENCHMARKS.parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(root / "src"), os.environ.get("PYTHONPATH"))))}
    result = subprocess.run(
        [sys.executable, str(script), "--help"], cwd=root, env=env, capture_output=True, text=True, timeout=180
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.startswith(f"usage: {script.name}"), result.stdout[:200]
