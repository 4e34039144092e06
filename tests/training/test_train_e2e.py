"""The real Hydra entry points on the tiny world: both phases, resume, eval, missing weights."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from wild_drive.batch import SLOTS

pytestmark = pytest.mark.slow


def _run(module: str, *overrides: str, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "offline", "HYDRA_FULL_ERROR": "0"}
    result = subprocess.run([sys.executable, "-m", module, *overrides], capture_output=True, text=True, env=env)
    if check and result.returncode != 0:
        raise AssertionError(
            f"{module} {overrides} failed ({result.returncode}):\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
        )
    return result


def _state(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=False)["state_dict"]


@pytest.fixture(scope="module")
def smoke_run(tiny_orc2p: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("smoke")
    result = _run("wild_drive.train", "+experiment=smoke", f"paths.data_dir={tiny_orc2p}", f"hydra.run.dir={run_dir}")
    (run_dir / "stdout.txt").write_text(result.stdout)  # a pipe, not a terminal
    return run_dir


def test_smoke_trains_both_phases_and_writes_checkpoints(smoke_run: Path):
    for phase in (1, 2):
        assert (smoke_run / f"phase{phase}" / "checkpoints" / "last.ckpt").is_file()
        assert json.loads((smoke_run / f"phase{phase}" / "done.json").read_text())["best"]
    metrics = json.loads((smoke_run / "metrics.json").read_text())
    assert "phase1/test/planning/fde_10s" in metrics and "phase2/test/slot_accuracy/mean" in metrics


def test_training_into_a_pipe_prints_a_line_per_epoch_with_the_rate_and_an_eta(smoke_run: Path):
    """``LineProgress`` (conf/callbacks/default.yaml): the smoke run's stdout is a pipe, so each phase's epoch (of
    ``limit_train_batches: 3`` steps) ends with one line."""
    import re

    lines = (smoke_run / "stdout.txt").read_text().splitlines()
    for phase in (1, 2):
        pattern = rf"phase{phase} epoch 1/1: step 3/3, \d+\.\d\d steps/s, \d+ (s|min \d\d s) so far, ETA 0 s"
        assert [line for line in lines if re.fullmatch(pattern, line)], (phase, lines[-20:])


def test_phase_two_changes_only_the_router(smoke_run: Path):
    from wild_drive.training.evaluate import load_module

    phase1 = json.loads((smoke_run / "phase1" / "done.json").read_text())["best"]
    phase2 = smoke_run / "phase2" / "checkpoints" / "last.ckpt"
    before, after = _state(Path(phase1)), _state(phase2)
    assert before.keys() == after.keys()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    module = load_module(str(phase2))
    router = {id(p) for p in module.model.bridge.router_parameters()}
    router_names = {f"model.{n}" for n, p in module.model.named_parameters() if id(p) in router}
    assert changed, "phase 2 changed nothing"
    assert changed <= router_names, f"phase 2 changed non-router tensors: {sorted(changed - router_names)[:5]}"


def test_eval_writes_every_slot(smoke_run: Path, tiny_orc2p: Path, tmp_path: Path):
    ckpt = smoke_run / "phase2" / "checkpoints" / "last.ckpt"
    for corruption in ([], ["corruption=camera_blackout", "severity=5"]):
        out, lines = tmp_path / f"metrics{len(corruption)}.json", tmp_path / f"predictions{len(corruption)}.jsonl"
        _run(
            "wild_drive.eval",
            f"ckpt={ckpt}",
            f"paths.data_dir={tiny_orc2p}",
            f"output_file={out}",
            f"predictions_file={lines}",
            f"hydra.run.dir={tmp_path / 'eval'}",
            "+trainer.limit_test_batches=2",
            *corruption,
        )
        report = json.loads(out.read_text())
        assert set(SLOTS) | {"mean"} <= set(report["slot_accuracy"])
        frames = [json.loads(line) for line in lines.read_text().splitlines()]
        assert len(frames) == report["samples"] > 0
        for slot in SLOTS:  # the per-frame answers are the ones the accuracy and the confusion count
            hits = sum(f["predicted_labels"].get(slot) == f["labels"][slot] for f in frames)
            assert hits / len(frames) == pytest.approx(report["slot_accuracy"][slot])
            assert sum(sum(row.values()) for row in report["slot_confusion"][slot].values()) == len(frames)
        assert set(SLOTS) <= set(report["baselines"]["majority_class"]["slot_accuracy"])
        assert {"fde_10s", "min_ade"} <= set(report["planning"])
        assert {"fde_10s", "min_ade"} <= set(report["baselines"]["constant_velocity"]["planning"])
        if corruption:
            assert report["corruption"] == {"name": "camera_blackout", "severity": 5}


def test_resume_gives_the_parameters_of_an_uninterrupted_run(tiny_orc2p: Path, tmp_path: Path):
    """Interrupted after the first epoch, which is the encoder warm-up (``phase1_encoder_epochs``), with the tiny
    default's switches (the encoders fixed after it, the schedule restarted): the resumed run goes on with the full
    losses, keeps the encoders as the warm-up left them, and ends with the uninterrupted run's parameters."""
    import csv

    common = [
        "+experiment=smoke",
        "phase=phase1",
        "test=false",
        "trainer.max_epochs=2",
        "phase.phase1_encoder_epochs=1",
        "phase.phase1_freeze_encoders=true",
        "phase.phase1_restart_schedule=true",
        f"paths.data_dir={tiny_orc2p}",
    ]
    _run("wild_drive.train", *common, f"hydra.run.dir={tmp_path / 'straight'}")
    (metrics_file,) = (tmp_path / "straight" / "phase1").rglob("metrics.csv")
    logged = {}  # epoch -> the training losses logged in it
    for row in csv.DictReader(metrics_file.open()):
        logged.setdefault(int(row["epoch"]), set()).update(
            k for k, v in row.items() if k.startswith("train/loss_") and v
        )
    assert logged[0] == {"train/loss_scene_slots"}  # the warm-up: only the head on the encoder tokens
    assert {"train/loss_text", "train/loss_waypoint", "train/loss_slots", "train/loss_scene_slots"} <= logged[1]
    interrupted = _run(
        "wild_drive.train",
        *common,
        f"hydra.run.dir={tmp_path / 'resumed'}",
        "+callbacks.interrupt._target_=wild_drive.training.callbacks.InterruptAtEpoch",
        "+callbacks.interrupt.epoch=1",
        check=False,
    )
    assert interrupted.returncode != 0 and not (tmp_path / "resumed" / "phase1" / "done.json").exists()
    warmed = _state(tmp_path / "resumed" / "phase1" / "checkpoints" / "last.ckpt")  # the end of the warm-up
    _run("wild_drive.train", *common, f"hydra.run.dir={tmp_path / 'resumed'}", "ckpt_path=last")
    straight = _state(tmp_path / "straight" / "phase1" / "checkpoints" / "last.ckpt")
    resumed = _state(tmp_path / "resumed" / "phase1" / "checkpoints" / "last.ckpt")
    assert straight.keys() == resumed.keys()
    different = [k for k in straight if not torch.equal(straight[k], resumed[k])]
    assert not different, f"resumed run differs in {different[:5]}"
    encoders = [k for k in resumed if k.startswith(("model.camera_encoder.", "model.lidar_encoder."))]
    assert encoders and all(torch.equal(warmed[k], resumed[k]) for k in encoders)  # fixed after the warm-up
    assert any(not torch.equal(warmed[k], resumed[k]) for k in resumed if k.startswith("model.llm."))


def test_pretrained_experiment_without_weights_names_what_is_missing(tiny_orc2p: Path, tmp_path: Path):
    empty = tmp_path / "no_weights"
    empty.mkdir()
    result = _run(
        "wild_drive.train",
        "+experiment=wild_drive_0_5b",
        f"paths.data_dir={tiny_orc2p}",
        f"paths.weights_dir={empty}",
        f"hydra.run.dir={tmp_path / 'run'}",
        "trainer.accelerator=cpu",
        check=False,
    )
    assert result.returncode != 0
    errors = [line for line in result.stderr.splitlines() if "MissingWeightsError:" in line]
    assert errors, result.stderr[-3000:]
    assert str(empty) in errors[-1] and "not found" in errors[-1]  # names the file that is missing
    assert "transformers/" not in result.stderr and "timm/models" not in result.stderr  # raised before the libraries


def test_a_failing_multirun_job_does_not_stop_the_others(tiny_orc2p: Path, tmp_path: Path):
    sweep = tmp_path / "sweep"
    result = _run(
        "wild_drive.train",
        "--multirun",
        "+experiment=smoke",
        "phase=phase1",
        "test=false",
        f"paths.data_dir={tiny_orc2p}",
        "planner.name=no_such_planner,gru",
        f"hydra.sweep.dir={sweep}",
        check=False,
    )
    assert result.returncode != 0  # the sweep reports its failed job
    assert (sweep / "0" / "failed.json").is_file()
    assert "unknown planner 'no_such_planner'" in json.loads((sweep / "0" / "failed.json").read_text())["error"]
    assert (sweep / "1" / "metrics.json").is_file()  # the next job still ran to the end


def test_rows_share_one_encoder_stage_and_a_router_free_row_runs_phase_one(tiny_orc2p: Path, tmp_path: Path):
    """``phase=encoders`` trains the warm-up alone; a Q-Former row from it (``encoders_from``) keeps those encoders,
    trains phase 1 only, and its captions can be evaluated on another frame's bridge tokens."""
    common = [
        "+experiment=smoke",
        "test=false",
        "trainer.max_epochs=2",
        "phase.phase1_encoder_epochs=1",
        f"paths.data_dir={tiny_orc2p}",
    ]
    _run("wild_drive.train", *common, "phase=encoders", f"hydra.run.dir={tmp_path / 'encoders'}")
    assert not (tmp_path / "encoders" / "phase2").exists()
    stage = tmp_path / "encoders" / "phase1" / "checkpoints" / "last.ckpt"
    _run(
        "wild_drive.train",
        *common,
        "bridge=qformer_tiny",
        f"encoders_from={stage}",
        f"hydra.run.dir={tmp_path / 'row'}",
    )
    assert (tmp_path / "row" / "phase1" / "done.json").is_file() and not (tmp_path / "row" / "phase2").exists()
    ours, theirs = _state(tmp_path / "row" / "phase1" / "checkpoints" / "last.ckpt"), _state(stage)
    encoders = [k for k in theirs if k.startswith(("model.camera_encoder.", "model.lidar_encoder."))]
    assert encoders and all(torch.equal(ours[k], theirs[k]) for k in encoders)
    out = tmp_path / "shuffled.json"
    _run(
        "wild_drive.eval",
        f"ckpt={tmp_path / 'row' / 'phase1' / 'checkpoints' / 'last.ckpt'}",
        f"paths.data_dir={tiny_orc2p}",
        "bridge_tokens=shuffled",
        f"output_file={out}",
        f"hydra.run.dir={tmp_path / 'eval'}",
        "+trainer.limit_test_batches=2",
    )
    assert json.loads(out.read_text())["bridge_tokens"] == "shuffled"
    bad = _run(
        "wild_drive.eval",
        f"ckpt={stage}",
        f"paths.data_dir={tiny_orc2p}",
        "bridge_tokens=swapped",
        f"hydra.run.dir={tmp_path / 'eval2'}",
        check=False,
    )
    assert bad.returncode != 0 and "bridge_tokens='swapped'" in bad.stderr + bad.stdout


def _train_losses(run_dir: Path) -> list[float]:
    import csv

    (metrics_file,) = (run_dir / "phase1").rglob("metrics.csv")
    return [float(row["train/loss"]) for row in csv.DictReader(metrics_file.open()) if row.get("train/loss")]


def test_a_row_from_an_encoder_stage_trains_the_same_on_its_cached_encoder_tokens(tiny_orc2p: Path, tmp_path: Path):
    """``data.encoder_cache=auto``: the tokens of the stage's frozen encoders are written beside its checkpoint, one file
    per encoder and split, read by every later row; the row's losses and weights are those of the row that runs its
    encoders (up to float rounding), with the mirror and the modality drop on."""
    common = [
        "+experiment=smoke",
        "test=false",
        "trainer.max_epochs=2",
        "phase.phase1_encoder_epochs=1",
        f"paths.data_dir={tiny_orc2p}",
    ]
    _run("wild_drive.train", *common, "phase=encoders", f"hydra.run.dir={tmp_path / 'encoders'}")
    stage = tmp_path / "encoders" / "phase1" / "checkpoints" / "last.ckpt"
    row = [
        *common,
        "phase=phase1",
        f"encoders_from={stage}",
        "data.augmentations=[mirror]",
        "phase.phase1_modality_drop=true",
    ]
    _run("wild_drive.train", *row, f"hydra.run.dir={tmp_path / 'run'}")
    for name in ("cached", "again"):  # the second reads what the first wrote
        _run("wild_drive.train", *row, "data.encoder_cache=auto", f"hydra.run.dir={tmp_path / name}")
    files = sorted((stage.parent / "encoder_tokens").iterdir())
    assert [f.name.split("-")[:2] for f in files] == [
        ["camera", "training"],
        ["camera", "validation"],
        ["lidar", "training"],
        ["lidar", "validation"],
    ]
    ran, cached, again = (_train_losses(tmp_path / name) for name in ("run", "cached", "again"))
    assert len(ran) == len(cached) > 0 and cached == again
    assert cached == pytest.approx(ran, rel=1e-4)
    ours, theirs = (_state(tmp_path / name / "phase1" / "checkpoints" / "last.ckpt") for name in ("cached", "run"))
    assert ours.keys() == theirs.keys()
    for key in ours:  # three steps of the warm-up's small rate: an update flipped by rounding moves a weight < 2e-4
        torch.testing.assert_close(ours[key], theirs[key], rtol=0, atol=2e-4, msg=key)
