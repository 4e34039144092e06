"""Every config group option and every experiment composes (with the real Hydra compose API)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from wild_drive.config import config_dir

CONF = Path(config_dir())
# Groups that are not part of the train app's composition (primary configs of other apps; table: the tables' sweeps,
# appended with +table=NAME and composed in tests/test_tables_multirun.py).
TRAIN_GROUPS = sorted(
    p.name
    for p in CONF.iterdir()
    if p.is_dir() and p.name not in {"experiment", "local", "hydra", "benchmark", "preset", "corruption", "table"}
)


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def _compose(overrides: list[str], config_name: str = "train"):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name=config_name, overrides=overrides, return_hydra_config=True)


def _resolve(cfg) -> dict:
    # hydra:runtime.* is only set inside a run; give it a value so interpolations resolve.
    cfg.hydra.runtime.output_dir = "/tmp/wild-drive-compose"
    from hydra.core.hydra_config import HydraConfig

    HydraConfig.instance().set_config(cfg)
    job = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    return OmegaConf.to_container(job, resolve=True)


GROUP_OPTIONS = [(group, option) for group in TRAIN_GROUPS for option in _options(group)]


@pytest.mark.parametrize(("group", "option"), GROUP_OPTIONS, ids=[f"{g}={o}" for g, o in GROUP_OPTIONS])
def test_every_group_option_composes(group, option):
    cfg = _compose([f"{group}={option}"])
    resolved = _resolve(cfg)
    assert group in resolved or group in {"debug"}


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_composes(experiment):
    cfg = _compose([f"+experiment={experiment}"])
    resolved = _resolve(cfg)
    for kind in ("camera_encoder", "lidar_encoder", "bridge", "llm", "planner"):
        component = resolved.get(kind)
        assert component is None or "name" in component, f"{experiment}: {kind} has no registry name"


def test_component_configs_name_registered_entries():
    """Every option of a component group names an entry of its registry (no dangling names)."""
    from wild_drive import registry

    for kind in ("camera_encoder", "lidar_encoder", "bridge", "llm", "planner"):
        for option in _options(kind):
            name = OmegaConf.load(CONF / kind / f"{option}.yaml")["name"]
            assert name in registry.names(kind), f"conf/{kind}/{option}.yaml names unregistered {kind} {name!r}"


def test_eval_config_composes():
    cfg = _compose(["ckpt=/some/model.ckpt"], config_name="eval")
    assert _resolve(cfg)["ckpt"] == "/some/model.ckpt"


def test_train_help_is_fast_and_lists_groups():
    start = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "wild_drive.train", "--help"], capture_output=True, text=True, check=True
    ).stdout
    elapsed = time.perf_counter() - start
    assert "bridge: " in out and "moroformer" in out and "experiment: " in out
    # --help must not import the heavy stack (torch, transformers): a generous bound, not a benchmark.
    assert elapsed < 15, f"--help took {elapsed:.1f}s"


def test_cfg_job_prints_the_composed_config():
    out = subprocess.run(
        [sys.executable, "-m", "wild_drive.train", "bridge=qformer", "--cfg", "job"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert OmegaConf.create(out).bridge.name == "qformer"


def test_configs_are_found_from_another_directory(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "wild_drive.eval", "ckpt=x", "--cfg", "job"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    ).stdout
    assert "ckpt: x" in out


def test_list_prints_one_line_per_kind():
    from wild_drive import registry

    out = subprocess.run(
        [sys.executable, "-m", "wild_drive", "list"], capture_output=True, text=True, check=True
    ).stdout
    lines = dict(line.split(":", 1) for line in out.strip().splitlines())
    assert list(lines) == registry.kinds()
    assert "straight_line" in lines["planner"]


def test_phase_settings_are_overridable_from_the_command_line():
    cfg = _compose(
        [
            "+experiment=wild_drive_tiny",
            "phase.settings.phase1.loss_weights.slots=3.0",
            "phase.settings.phase2.max_epochs=2",
        ]
    )
    assert cfg.phase.settings.phase1.loss_weights.slots == 3.0
    assert cfg.phase.settings.phase2.max_epochs == 2
    assert cfg.phase.settings.phase1.optimizer.lr == 1.0e-3  # the experiment's own phase-1 settings stay
    assert set(cfg.phase.settings) == {"phase1", "phase2"}
