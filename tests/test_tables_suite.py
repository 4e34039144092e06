"""The paper's tables' runs on the tiny world (one seed, two steps a phase, clean evaluations): the table files exist
with every row, a rerun runs nothing again, an interrupted training resumes alone, and a failed evaluation is a marked
row. The ``variants`` table (MoRo-Former's options, each a unit-tested bridge option on the same row machinery) is
left out: its nine trainings would double the test's time."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wild_drive.tables.spec import TABLES

pytestmark = pytest.mark.slow
PAPER_TABLES = [name for name in TABLES if name != "variants"]

TRAIN = [
    "trainer.max_epochs=2",
    "phase.phase1_encoder_epochs=1",
    "+trainer.limit_train_batches=2",
    "+trainer.limit_val_batches=1",
    "phase.settings.phase2.max_epochs=1",
    "data.batch_size=2",
    "callbacks.progress_bar=null",
    "+max_new_tokens=8",
]
EVAL = ["+trainer.limit_test_batches=1", "data.batch_size=2"]


def _suite(data: Path, runs: Path, out: Path, *eval_overrides: str) -> subprocess.CompletedProcess:
    args = [
        sys.executable,
        "-m",
        "wild_drive.tables.suite",
        "--data-dir",
        str(data),
        "--runs",
        str(runs),
        "--seeds",
        "0",
        "--out",
        str(out),
        "--tables",
        *PAPER_TABLES,
        "--evaluations",
        "clean",
        "--train",
        *TRAIN,
        "--eval",
        *EVAL,
        *eval_overrides,
    ]
    env = {**os.environ, "WANDB_MODE": "offline", "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(args, capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def _rows(path: Path) -> list[dict[str, str]]:
    text = path.read_text()
    return list(csv.DictReader(io.StringIO("".join(s + "\n" for s in text.splitlines() if not s.startswith("#")))))


def _jobs(runs: Path) -> list[str]:
    return [json.loads(line)["job"] for line in (runs / "timings.jsonl").read_text().splitlines()]


def test_each_tables_runs_give_its_files_and_a_rerun_resumes_only_what_is_missing(tiny_orc2p: Path, tmp_path: Path):
    runs, out = tmp_path / "runs", tmp_path / "tables"
    _suite(tiny_orc2p, runs, out)
    for name, table in ((name, TABLES[name]) for name in PAPER_TABLES):
        for suffix in (".csv", ".md", ".tex", ".png"):
            assert (out / f"{name}{suffix}").is_file(), f"{name}{suffix} missing"
        rows = _rows(out / f"{name}.csv")
        assert [(r["row"], r["evaluation"]) for r in rows] == [(r.label, r.evaluation) for r in table.rows]
        for row in rows:  # the clean rows ran; the others (not asked for) are there, marked
            if row["evaluation"] != "clean":
                assert row["status"] == "not run", row
            elif row["group"].startswith(("weather: ", "illumination: ")):  # one test sequence: one weather, one light
                assert row["status"] == "ok" or row["status"].startswith("no test frames with"), row
            else:
                assert row["status"] == "ok", row
    conditions = [r for r in _rows(out / "robustness.csv") if r["group"].startswith("weather: ")]
    assert sum(r["status"] == "ok" for r in conditions) == 4  # the test sequence's weather, for each of the 4 models
    header = (out / "captioning.md").read_text()
    assert "python -m wild_drive.tables.suite" in header and "git " in header
    captioning = {r["experiment"]: r for r in _rows(out / "captioning.csv")}
    assert all(captioning[e]["BERT-P mean"] and captioning[e]["params (M) mean"] for e in captioning)
    planning = {r["row"]: r for r in _rows(out / "planning.csv")}
    assert planning["constant velocity"]["FDE@10s (m) mean"] and planning["CoverNet (no LLM)"]["minADE@5 mean"]
    assert (out / "orc2p_statistics.md").is_file() and (out / "tables.md").is_file()
    first = _jobs(runs)
    experiments = {row.experiment for name in PAPER_TABLES for row in TABLES[name].rows}
    assert first.count("seed 0 encoder stage") == 1 and len(first) == 1 + 2 * len(experiments)  # trained, evaluated

    # interrupted: covernet's training had not finished (no done.json / metrics.json); wild_drive_tiny's clean
    # evaluation fails this time (a scorer that does not exist)
    row = runs / "seed0" / "covernet_tiny"
    for stale in (
        row / "train" / "metrics.json",
        row / "train" / "phase1" / "done.json",
        row / "clean.json",
        runs / "seed0" / "wild_drive_tiny" / "clean.json",
    ):
        stale.unlink()
    _suite(tiny_orc2p, runs, out, "bertscore.model=/nonexistent/scorer")
    assert sorted(_jobs(runs)[len(first) :]) == [
        "seed 0 covernet_tiny clean",
        "seed 0 covernet_tiny training",
        "seed 0 wild_drive_tiny clean",
    ]
    assert (row / "train" / "metrics.json").is_file()
    captioning = {r["experiment"]: r for r in _rows(out / "captioning.csv")}
    assert captioning["wild_drive_tiny"]["status"].startswith("FAILED: evaluation clean failed")
    assert captioning["wild_drive_tiny"]["B-1 mean"] == "" and captioning["qformer_tiny"]["status"] == "ok"
    assert "(FAILED: evaluation clean failed" in (out / "captioning.md").read_text()
