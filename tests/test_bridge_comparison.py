"""``scripts/bridge_comparison.py``'s tables: each row the mean over the seeds that ran it, with each seed's mean."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from wild_drive.batch import SLOTS

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bridge_comparison.py"


def _module():
    spec = importlib.util.spec_from_file_location("bridge_comparison", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _report(accuracy: float, fde: float, shares=None) -> dict:
    scores = {slot: accuracy for slot in (*SLOTS, "mean")}
    report = {"slot_accuracy": scores, "planning": {"fde_10s": fde},
              "baselines": {"majority_class": {"slot_accuracy": {slot: 0.25 for slot in (*SLOTS, "mean")}}}}
    if shares:
        report["routing_share"] = shares
    return report


def test_rows_average_the_seeds_that_ran_them():
    module = _module()
    routed = {"lidar": 0.0, "camera": 0.5, "fusion": 0.5}
    reports = {0: {"a": {"clean": _report(0.6, 8.0, routed)}, "b": {"clean": _report(0.5, 10.0)}},
               1: {"a": {"clean": _report(0.7, 9.0, {"lidar": 1.0, "camera": 0.0, "fusion": 0.0})}}}
    text = module.markdown(reports, "python scripts/bridge_comparison.py --seeds 0 1")
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| a ") or line.startswith("| b ")}
    cells = rows["a"].strip("| ").split(" | ")
    assert cells[2:2 + len(SLOTS) + 1] == ["65.0"] * (len(SLOTS) + 1)  # (60 + 70) / 2
    assert cells[-3:] == ["8.50", "50 / 25 / 25", "0: 60.0, 1: 70.0"]
    assert rows["b"].rstrip(" |").endswith("0: 50.0")  # seed 1 did not run b: its mean is seed 0's alone
    assert "| majority class | - | " + " | ".join(["25.0"] * (len(SLOTS) + 1)) in text
    assert "`python scripts/bridge_comparison.py --seeds 0 1`" in text
