"""Smoke test of ``benchmarks/diagnostics/oracle_probe.py``: on the tiny world it answers every slot from what the
sensors recorded, and on the slots whose rule it shares with the labels (the drivable area, the obstacle) it agrees
with them, so the labels count exactly the obstacles the sensors show."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "diagnostics" / "oracle_probe.py"


def test_oracle_probe_answers_every_slot(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(BENCHMARK.parent))
    monkeypatch.setattr(
        sys, "argv", ["oracle_probe.py", "--preset", "tiny", "--split", "testing", "--train-stride", "2"]
    )
    runpy.run_path(str(BENCHMARK), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(out) if "oracle agreement with the labels" in line)
    rows = dict(line.split()[:2] for line in out[header + 1 : header + 11])
    module = runpy.run_path(str(BENCHMARK))
    assert list(rows) == list(module["SLOT_ORDER"])
    assert all(0.0 <= float(v) <= 100.0 for v in rows.values())
    for slot in ("availability", "obstacle", "obstacle_direction", "obstacle_distance"):
        assert float(rows[slot]) == 100.0, (slot, rows)
