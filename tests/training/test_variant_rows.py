"""Each row of the ``variants`` table trains at the smoke size: what its experiment sets over ``wild_drive_tiny``
(read from the two composed configs, not listed here) applied to ``+experiment=smoke``, one training step in-process.
The tables suite's test runs the paper's tables end to end; this keeps the variants' options trainable without their
nine trainings."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from wild_drive.config import config_dir
from wild_drive.tables.spec import TABLES
from wild_drive.training.run import build_phase

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py

BASE = "wild_drive_tiny"
VARIANTS = sorted({row.experiment for row in TABLES["variants"].rows} - {BASE})
GROUPS = ("bridge", "phase")  # what the variant rows change (a row that changes more fails the check below)


def _composed(*overrides: str):
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=["paths.data_dir=/nonexistent", *overrides], return_hydra_config=True)


def _flat(node, prefix: str) -> dict[str, object]:
    if isinstance(node, dict):
        return {k: v for key, value in node.items() for k, v in _flat(value, f"{prefix}.{key}").items()}
    return {prefix: node}


def _settings(cfg) -> dict[str, object]:
    return {k: v for group in GROUPS for k, v in _flat(OmegaConf.to_container(cfg[group], resolve=True), group).items()}


def variant_overrides(experiment: str) -> list[str]:
    """Hydra overrides that turn ``wild_drive_tiny`` into ``experiment``: its phase choice, then each changed key."""
    cfg = _composed(f"+experiment={experiment}")
    choice = cfg.hydra.runtime.choices["phase"]
    base = _composed(f"+experiment={BASE}", f"phase={choice}")
    ours, theirs = _settings(cfg), _settings(base)
    assert ours.keys() >= theirs.keys(), f"{experiment} drops {sorted(theirs.keys() - ours.keys())}"
    changed = [f"{'+' if key not in theirs else ''}{key}={ours[key]}" for key in ours if ours[key] != theirs.get(key)]
    kept = (*GROUPS, "task_name", "hydra")  # the rest of the config is the base row's
    others = {k: v for k, v in OmegaConf.to_container(cfg, resolve=False).items() if k not in kept}
    plain_base = OmegaConf.to_container(_composed(f"+experiment={BASE}"), resolve=False)
    assert others == {k: v for k, v in plain_base.items() if k not in kept}, experiment
    return [f"phase={choice}", *(c.replace(" ", "") for c in changed)]


def test_a_variant_is_read_as_its_own_options():
    assert variant_overrides("wild_drive_tiny_task_self_attention") == ["phase=two_phase", "bridge.self_attention=task"]
    assert variant_overrides("wild_drive_tiny_route_loss") == ["phase=phase2", "phase.route_target=loss"]


@pytest.mark.parametrize("experiment", VARIANTS)
def test_each_variant_row_trains_a_step_at_the_smoke_size(experiment, smoke_config, tiny_orc2p):
    cfg = smoke_config(*variant_overrides(experiment), f"paths.data_dir={tiny_orc2p}")
    phase = int(cfg.phase.phases[0])  # the route-loss row is phase 2 only
    torch.manual_seed(0)
    module, datamodule = build_phase(cfg, phase)
    before = {name: p.detach().clone() for name, p in module.named_parameters() if p.requires_grad}
    trainer = L.Trainer(
        max_steps=1,
        limit_train_batches=1,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=datamodule)
    after = dict(module.named_parameters())
    moved = [name for name, value in before.items() if not torch.equal(value, after[name].detach())]
    assert before and moved, f"{experiment}: one step moved none of its {len(before)} trainable tensors"
    assert all(torch.isfinite(after[name]).all() for name in moved), experiment
