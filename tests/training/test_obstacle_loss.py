"""``obstacle_head`` in the model: with ``obstacle_head={name: cells}`` phase 1 reads the obstacle locations,
adds ``L_obstacle`` on batches that have them, trains the head, and its gradient reaches the LiDAR encoder only."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from _dense_heads import first_and_last, reached
from wild_drive.training.module import WildDriveModule

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def module(smoke_components):
    torch.manual_seed(0)
    return WildDriveModule(components=smoke_components("obstacle_head={name: cells}"), phase=1)


@pytest.fixture(scope="module")
def batch(tiny_orc2p):
    return first_and_last(tiny_orc2p, obstacle_location=True)


def test_obstacle_loss_trains_the_head_and_the_lidar_encoder(module, batch):
    assert batch.extras["obstacle_present"].all()
    model = module.model
    model.set_routing("all")
    assert "obstacle_head" in module.trainable_modules()
    losses = model(batch).losses
    assert "obstacle" in losses and torch.isfinite(losses["obstacle"])
    model.zero_grad()
    losses["obstacle"].backward()

    assert reached(model.obstacle_head) and reached(model.lidar_encoder)
    assert not reached(model.camera_encoder) and not reached(model.planner)
    model.zero_grad()
    without = replace(batch, extras={"availability": batch.extras["availability"]})
    with torch.no_grad():
        assert "obstacle" not in model(without).losses


def test_phase_one_reads_the_locations_only_with_the_head(smoke_config):
    from wild_drive.training.run import build_phase

    def datamodules(*overrides: str):
        cfg = smoke_config(*overrides)
        return build_phase(cfg, 1)[1], build_phase(cfg, 2)[1]

    phase1, phase2 = datamodules("obstacle_head={name: cells}")
    assert phase1.obstacle_location and not phase2.obstacle_location
    assert not datamodules()[0].obstacle_location


def test_cells_roles_adds_the_role_loss_of_the_listed_obstacles(smoke_components, batch):
    from wild_drive.models.heads.obstacle import ObstacleCells

    torch.manual_seed(0)
    model = WildDriveModule(
        components=smoke_components("obstacle_head={name: cells_roles, role_weight: 2.0}"), phase=1
    ).model
    model.set_routing("all")
    assert batch.extras["obstacle_roles_present"].all() and (batch.extras["obstacle_roles"][..., 2] > 0).any()
    head = model.obstacle_head
    with torch.no_grad():
        scene = model.encode(batch)
        total, cells, roles = (
            head.loss(scene, batch),
            ObstacleCells.loss(head, scene, batch),
            head.role_loss(scene, batch),
        )
    assert roles > 0 and torch.isclose(total, cells + 2.0 * roles)
    model.zero_grad()
    model(batch).losses["obstacle"].backward()
    assert reached(head.roles) and reached(model.lidar_encoder) and not reached(model.camera_encoder)
    model.zero_grad()
