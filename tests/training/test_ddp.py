"""``trainer=ddp`` with two CPU processes (gloo) through the real entry point: the ranks end with the same parameters, and
the logged metrics are the ranks' mean, not rank 0's alone."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.slow
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def ddp_run(tiny_orc2p: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    run_dir, probe_dir = tmp_path_factory.mktemp("ddp"), tmp_path_factory.mktemp("probe")
    env = {
        **os.environ,
        "WANDB_MODE": "offline",
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
    }
    overrides = [
        "+experiment=smoke",
        f"paths.data_dir={tiny_orc2p}",
        f"hydra.run.dir={run_dir}",
        "trainer=ddp",
        "trainer.devices=2",
        "trainer.accelerator=cpu",
        "phase.phases=[1]",
        "trainer.limit_train_batches=2",
        "trainer.limit_test_batches=1.0",
        "+trainer.num_sanity_val_steps=0",
        "+callbacks.probe._target_=_rank_probe.RankProbe",
        f"+callbacks.probe.out_dir={probe_dir}",
    ]
    result = subprocess.run(
        [sys.executable, "-m", "wild_drive.train", *overrides], capture_output=True, text=True, env=env, timeout=300
    )
    assert result.returncode == 0, f"DDP training failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    ranks = [torch.load(probe_dir / f"rank{r}.pt", weights_only=False) for r in range(2)]
    return run_dir, ranks


def _logged(run_dir: Path) -> list[dict[str, str]]:
    (metrics,) = run_dir.glob("phase1/csv/*/metrics.csv")
    with metrics.open() as f:
        return list(csv.DictReader(f))


def _mean(pairs) -> float:
    return sum(loss * size for loss, size in pairs) / sum(size for _, size in pairs)


def test_two_processes_end_with_the_same_parameters(ddp_run):
    _, ranks = ddp_run
    assert [r["world_size"] for r in ranks] == [2, 2]
    first, second = (r["state"] for r in ranks)
    assert first.keys() == second.keys()
    different = [k for k in first if not torch.equal(first[k], second[k])]
    assert not different, f"the ranks' weights differ: {different[:5]}"


def test_logged_training_loss_is_the_ranks_mean(ddp_run):
    run_dir, ranks = ddp_run
    steps = [{step: (loss, size) for step, loss, size in r["train"]} for r in ranks]
    assert steps[0].keys() == steps[1].keys() and len(steps[0]) == 2
    logged = {int(row["step"]): float(row["train/loss"]) for row in _logged(run_dir) if row.get("train/loss")}
    for step, (loss0, size0) in steps[0].items():
        loss1, size1 = steps[1][step]
        assert loss0 != pytest.approx(loss1, rel=1e-4), "both ranks computed the same loss: the check would not tell"
        # the probe reads the step count after the optimiser step, the logger the one before it
        assert logged[step - 1] == pytest.approx(_mean([(loss0, size0), (loss1, size1)]), rel=1e-5)


def test_logged_validation_loss_is_the_mean_over_both_ranks_batches(ddp_run):
    run_dir, ranks = ddp_run
    own = [_mean(r["val"]) for r in ranks]
    assert own[0] != pytest.approx(own[1], rel=1e-4), (
        "both ranks saw the same validation loss: the check would not tell"
    )
    (logged,) = [float(row["val/loss"]) for row in _logged(run_dir) if row.get("val/loss")]
    assert logged == pytest.approx(_mean(ranks[0]["val"] + ranks[1]["val"]), rel=1e-5)


def test_the_test_split_is_scored_whole_from_both_ranks_shards(ddp_run, tiny_orc2p):
    run_dir, _ = ddp_run
    assert (run_dir / "phase1" / "done.json").is_file()
    frames = [json.loads(line) for line in (tiny_orc2p / "orc2p" / "testing.jsonl").read_text().splitlines()]
    report = json.loads((run_dir / "phase1" / "test_metrics.json").read_text())
    assert report["samples"] == len(frames)  # every frame once: neither one rank's shard nor the sampler's padding
    records = [json.loads(line) for line in (run_dir / "phase1" / "test_records.jsonl").read_text().splitlines()]
    assert [r["timestamp"] for r in records] == [f["timestamp"] for f in frames]  # the one-process order
