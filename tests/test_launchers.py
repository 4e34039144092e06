"""The Hydra launchers: ``hydra/launcher=slurm`` composes into submitit's SLURM launcher (no SLURM here), and a
``hydra/launcher=joblib`` multirun runs its jobs in parallel worker processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import get_class

from wild_drive.config import config_dir


def _hydra(*overrides: str):
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=list(overrides), return_hydra_config=True).hydra


def test_slurm_launcher_takes_partition_gpus_and_time_from_the_config():
    launcher = _hydra(
        "hydra/launcher=slurm",
        "hydra.launcher.partition=gpu",
        "hydra.launcher.gpus_per_node=4",
        "hydra.launcher.tasks_per_node=4",
        "hydra.launcher.timeout_min=90",
    ).launcher
    from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher

    assert get_class(launcher._target_) is SlurmLauncher
    assert (launcher.partition, launcher.gpus_per_node, launcher.tasks_per_node, launcher.timeout_min) == (
        "gpu",
        4,
        4,
        90,
    )
    assert launcher.nodes == 1 and launcher.max_num_timeout == 0  # the file's values over the plugin's defaults
    assert _hydra("hydra/launcher=slurm").launcher.gpus_per_node == 8


def test_slurm_launcher_rejects_a_misspelt_option():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException):
        _hydra("hydra/launcher=slurm", "hydra.launcher.partiton=gpu")


@pytest.mark.slow
def test_joblib_multirun_runs_both_jobs(tiny_orc2p: Path, tmp_path: Path):
    # the train app with no phase: each job claims its run folder (fingerprint.json) and writes metrics.json
    env = {**os.environ, "WANDB_MODE": "offline", "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "wild_drive.train",
            "-m",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            "+experiment=smoke",
            f"paths.data_dir={tiny_orc2p}",
            f"hydra.sweep.dir={tmp_path}",
            "phase.phases=[]",
            "seed=3,4",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, f"joblib multirun failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    assert "Joblib.Parallel(n_jobs=2" in result.stdout + result.stderr
    seeds = sorted(
        json.loads((tmp_path / str(job) / "fingerprint.json").read_text())["config"]["seed"] for job in (0, 1)
    )
    assert seeds == [3, 4]
    assert all((tmp_path / str(job) / "metrics.json").is_file() for job in (0, 1))
