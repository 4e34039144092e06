"""The tables as Hydra multiruns (``python -m wild_drive.train --multirun +table=NAME``): each table config sweeps its
rows' experiments, a joblib multirun and the suite give the same cells, a submitit_local multirun of a small table
completes and resumes a job killed mid-training, and the collector reads the jobs' ``.hydra/`` and refuses a folder
mixing code revisions or data."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from wild_drive.config import config_dir
from wild_drive.tables.__main__ import main as write_tables
from wild_drive.tables.multirun import register_resolver, training_overrides
from wild_drive.tables.spec import TABLES, TRAINING

CONF = Path(config_dir())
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
ENV = {**os.environ, "WANDB_MODE": "offline", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}  # one thread: same sums


def _sweep(*overrides: str):
    register_resolver()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=list(overrides), return_hydra_config=True)
    return cfg, str(cfg.hydra.sweeper.params["+experiment"]).split(",")


def test_each_table_config_sweeps_the_experiments_of_its_rows():
    assert sorted(p.stem for p in (CONF / "table").glob("*.yaml")) == sorted([*TABLES, "all"])
    for name, tables in [*((n, [t]) for n, t in TABLES.items()), ("all", list(TABLES.values()))]:
        cfg, swept = _sweep(f"+table={name}")
        experiments = {row.experiment for table in tables for row in table.rows}
        bases = {TRAINING[e].after for e in experiments if e in TRAINING and TRAINING[e].after}
        assert cfg.table.name == name and sorted(swept) == sorted(experiments | bases), name
        assert len(swept) == len(set(swept)) and all((CONF / "experiment" / f"{e}.yaml").is_file() for e in swept)
    assert len(_sweep("+table=all")[1]) == 18  # the 18 experiments docs/tables.md lists
    _, clean_only = _sweep("+table=bridges", "table.evaluations=[shuffled_bridge]")
    assert sorted(clean_only) == [
        "qformer_tiny",
        "qformer_tiny_sensor_drop",
        "wild_drive_tiny",
        "wild_drive_tiny_route_loss",
    ]
    _, robust = _sweep("+table=robustness", "table.evaluations=[haze_s3]")
    assert len(robust) == 4  # every robustness model has a haze row


def test_a_jobs_trainings_take_its_overrides_but_the_tables_own():
    task = [
        "+table=bridges",
        "+experiment=qformer_tiny",
        "seed=2",
        "table.evaluations=[clean]",
        "paths.data_dir=/d",
        "trainer.max_epochs=2",
        "+trainer.limit_train_batches=2",
        "ckpt_path=last",
        "data.batch_size=2",
    ]
    assert training_overrides(task) == ["trainer.max_epochs=2", "+trainer.limit_train_batches=2", "data.batch_size=2"]


def _rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    text = "".join(line + "\n" for line in path.read_text().splitlines() if not line.startswith("#"))
    return {(r["experiment"], r["evaluation"] + "/" + r["row"]): r for r in csv.DictReader(io.StringIO(text))}


def _report(code: str, manifests: str = "m1") -> dict:
    return {
        "samples": 4,
        "slot_accuracy": {"mean": 0.5},
        "fingerprint": {"step": "eval", "code": code, "inputs": {"checkpoint": "c", "manifests": manifests}},
    }


def _job(folder: Path, table: str, experiment: str, seed: int, *extra: str) -> None:
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "config.yaml").write_text(f"seed: {seed}\ntable:\n  name: {table}\n")
    overrides = [f"+experiment={experiment}", f"+table={table}", f"seed={seed}", *extra]
    (folder / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))


def test_the_collector_reads_multirun_jobs_and_refuses_mixed_code_or_data(tmp_path, write_json, capsys):
    runs = tmp_path / "runs"
    for seed in (0, 1):
        write_json(runs / f"seed{seed}" / "wild_drive_tiny" / "clean.json", _report("source aaa"))
        _job(
            runs / "jobs" / "captioning" / f"seed{seed}_wild_drive_tiny",
            "captioning",
            "wild_drive_tiny",
            seed,
            "trainer.max_epochs=2",
        )
    assert write_tables(["--runs", str(runs), "--out", str(tmp_path / "out"), "--tables", "captioning"]) == 0
    ours = _rows(tmp_path / "out" / "captioning.csv")[
        ("wild_drive_tiny", "clean/Wild-Drive (MoRo-Former, camera + LiDAR)")
    ]
    assert ours["seeds"] == "0 1" and ours["slot acc. % mean"] == "50"  # the seeds come from the jobs' .hydra/
    header = (tmp_path / "out" / "captioning.md").read_text()
    assert "python -m wild_drive.train --multirun +table=captioning trainer.max_epochs=2 seed=0,1" in header
    assert "code revision source aaa" in header

    write_json(
        runs / "seed1" / "wild_drive_tiny" / "train" / "fingerprint.json",
        {"step": "train", "code": "source bbb", "inputs": {"manifests": "m1"}},
    )
    capsys.readouterr()
    assert write_tables(["--runs", str(runs), "--out", str(tmp_path / "out2"), "--tables", "captioning"]) == 2
    error = capsys.readouterr().err
    assert str(runs) in error and "2 code revisions" in error
    assert (
        "source bbb: seed1/wild_drive_tiny/train/fingerprint.json" in error
        and "source aaa: seed0/wild_drive_tiny/clean.json" in error
    )
    assert not (tmp_path / "out2" / "captioning.csv").exists()

    write_json(
        runs / "seed1" / "wild_drive_tiny" / "train" / "fingerprint.json",
        {"step": "train", "code": "source aaa", "inputs": {"manifests": "m1"}},
    )
    write_json(runs / "seed1" / "wild_drive_tiny" / "clean.json", _report("source aaa", manifests="m2"))
    assert write_tables(["--runs", str(runs), "--out", str(tmp_path / "out3"), "--tables", "captioning"]) == 2
    error = capsys.readouterr().err
    assert (
        "2 data fingerprints" in error
        and "m2: seed1/wild_drive_tiny/clean.json" in error
        and "code revision" not in error
    )
    assert (
        write_tables(["--runs", str(runs), "--out", str(tmp_path / "out3"), "--tables", "captioning", "--allow-mixed"])
        == 0
    )
    assert "data fingerprint m1, m2" in (tmp_path / "out3" / "captioning.md").read_text()


def _multirun(*overrides: str, env=ENV, timeout=3600) -> subprocess.CompletedProcess:
    """The multirun in a session of its own: whatever it started (workers, submitit's local jobs) ends with it."""
    command = [
        sys.executable,
        "-m",
        "wild_drive.train",
        "--multirun",
        *TRAIN,
        "table.eval_overrides=[" + ",".join(f'"{o}"' for o in EVAL) + "]",
        *overrides,
    ]  # the last of a key wins
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # its group: the jobs a failed or timed-out sweep left running
        except ProcessLookupError:
            pass
        process.wait()
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


def _timings(runs: Path) -> list[tuple[str, bool]]:
    return [(r["job"], r["ok"]) for r in map(json.loads, (runs / "timings.jsonl").read_text().splitlines())]


def _collect(runs: Path, out: Path) -> dict:
    result = subprocess.run(
        [sys.executable, "-m", "wild_drive.tables", "--runs", str(runs), "--out", str(out), "--tables", "bridges"],
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return _rows(out / "bridges.csv")


@pytest.mark.slow
def test_a_joblib_multirun_and_the_suite_give_the_same_cells(tiny_orc2p: Path, tmp_path: Path):
    # two jobs at once, both needing the stage, one needing the other's training: each is made once
    sweep = tmp_path / "multirun"
    result = _multirun(
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "+table=bridges",
        "seed=0",
        "+experiment=wild_drive_tiny,wild_drive_tiny_route_loss",
        "table.evaluations=[clean]",
        f"paths.data_dir={tiny_orc2p}",
        f"hydra.sweep.dir={sweep}",
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in result.stdout + result.stderr
    assert sorted(_timings(sweep)) == sorted(
        [
            ("seed 0 encoder stage", True),
            ("seed 0 wild_drive_tiny training", True),
            ("seed 0 wild_drive_tiny_route_loss training", True),
            ("seed 0 wild_drive_tiny clean", True),
            ("seed 0 wild_drive_tiny_route_loss clean", True),
        ]
    )
    assert sorted(p.name for p in (sweep / "jobs" / "bridges").iterdir()) == [
        "seed0_wild_drive_tiny",
        "seed0_wild_drive_tiny_route_loss",
    ]

    suite = tmp_path / "suite"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "wild_drive.tables.suite",
            "--data-dir",
            str(tiny_orc2p),
            "--runs",
            str(suite),
            "--seeds",
            "0",
            "--out",
            str(tmp_path / "suite_tables"),
            "--tables",
            "bridges",
            "--evaluations",
            "clean",
            "--experiments",
            "wild_drive_tiny",
            "wild_drive_tiny_route_loss",
            "--train",
            *TRAIN,
            "--eval",
            *EVAL,
        ],
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert sorted(_timings(suite)) == sorted(_timings(sweep))  # the same pieces, each once

    from_multirun, from_suite = _collect(sweep, tmp_path / "a"), _collect(suite, tmp_path / "b")
    ran = [key for key, row in from_multirun.items() if row["status"] == "ok"]
    assert len(ran) == 3  # MoRo-Former's two clean rows and the majority class of wild_drive_tiny's report
    for key in ran:
        assert from_multirun[key] == from_suite[key], key
    assert from_multirun.keys() == from_suite.keys()
    assert from_multirun[("qformer_tiny", "clean/Q-Former")]["status"] == "not run"  # not swept or asked for here
    assert from_suite[("qformer_tiny", "clean/Q-Former")]["status"] == "not run"


KILL_DRILL = '''
import os
import signal

import lightning as L


class KillAtEpoch(L.Callback):
    """SIGKILL this process at the start of epoch ``epoch``: no handler, no clean-up, as a node going down."""

    def __init__(self, epoch):
        self.epoch = int(epoch)

    def on_train_epoch_start(self, trainer, pl_module):
        if trainer.current_epoch == self.epoch:
            os.kill(os.getpid(), signal.SIGKILL)
'''


@pytest.mark.slow
def test_a_submitit_local_multirun_of_a_table_resumes_a_killed_job(tiny_orc2p: Path, tmp_path: Path):
    drill = tmp_path / "drill"
    drill.mkdir()
    (drill / "kill_drill.py").write_text(KILL_DRILL)
    sweep, src = tmp_path / "multirun", Path(__file__).resolve().parents[1] / "src"
    common = [
        "hydra/launcher=submitit_local",
        "+table=bridges",
        "seed=0",
        "table.evaluations=[clean]",
        f"paths.data_dir={tiny_orc2p}",
        f"hydra.sweep.dir={sweep}",
        "trainer.max_epochs=3",
    ]  # phase 1: 2 epochs
    env = {**ENV, "PYTHONPATH": os.pathsep.join([str(drill), str(src), ENV.get("PYTHONPATH", "")])}
    killed = _multirun(
        *common,
        "+experiment=qformer_tiny",
        "+callbacks.kill._target_=kill_drill.KillAtEpoch",
        "+callbacks.kill.epoch=1",
        env=env,
    )
    assert killed.returncode != 0
    train = sweep / "seed0" / "qformer_tiny" / "train"
    assert (train / "phase1" / "checkpoints" / "last.ckpt").is_file() and not (train / "metrics.json").exists()
    assert _timings(sweep) == [("seed 0 encoder stage", True)]  # the killed piece wrote no line

    # the killed job and another at once, no drill (two of the table's four models: the other two train as these do)
    result = _multirun(*common, "+experiment=qformer_tiny,wild_drive_tiny", env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Restoring states from the checkpoint path at" in (train / "train.log").read_text()  # resumed, not restarted
    jobs = [job for job, _ in _timings(sweep)]
    assert jobs.count("seed 0 encoder stage") == 1 and jobs.count("seed 0 qformer_tiny training") == 1
    assert all(ok for _, ok in _timings(sweep)) and len(jobs) == 1 + 2 * 2
    rows = _collect(sweep, tmp_path / "tables")
    clean = {(experiment, key): row["status"] for (experiment, key), row in rows.items() if key.startswith("clean/")}
    assert sorted(e for (e, _), status in clean.items() if status == "ok") == [
        "qformer_tiny",
        "wild_drive_tiny",
        "wild_drive_tiny",
    ]  # the two models and the majority class of wild_drive_tiny's report
    assert sorted(e for (e, _), status in clean.items() if status != "ok") == [
        "qformer_tiny_sensor_drop",
        "wild_drive_tiny_route_loss",
    ]
