"""``freespace_head`` in the model: the smoke experiment with ``freespace_head={name: cells}`` adds
``L_freespace`` on batches with a ``gt_image`` mask, trains the head, and its gradient reaches both encoders."""

from __future__ import annotations

import pytest
import torch

from _dense_heads import first_and_last, reached
from wild_drive.training.module import WildDriveModule

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def module(smoke_components):
    torch.manual_seed(0)
    return WildDriveModule(components=smoke_components("freespace_head={name: cells}"), phase=1)


@pytest.fixture(scope="module")
def batch(tiny_orc2p):
    return first_and_last(tiny_orc2p, freespace=True)


def test_freespace_head_is_off_by_default(smoke_components):
    assert smoke_components()["freespace_head"] is None


def test_freespace_loss_trains_the_head_and_both_encoders(module, batch):
    assert batch.extras["freespace_present"].all()
    model = module.model
    model.set_routing("all")
    assert "freespace_head" in module.trainable_modules()
    losses = model(batch).losses
    assert "freespace" in losses and torch.isfinite(losses["freespace"])
    model.zero_grad()
    losses["freespace"].backward()

    assert reached(model.freespace_head) and reached(model.camera_encoder) and reached(model.lidar_encoder)
    assert not reached(model.planner)
    model.zero_grad()


def test_no_mask_no_freespace_loss(module, batch):
    from dataclasses import replace

    unmasked = replace(batch, extras={"availability": batch.extras["availability"]})
    module.model.set_routing("all")
    with torch.no_grad():
        losses = module.model(unmasked).losses
    assert "freespace" not in losses and "waypoint" in losses
