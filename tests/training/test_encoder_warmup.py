"""``phase1_encoder_epochs``: the first phase-1 epochs train only the encoders through the heads on their tokens
(``L_scene_slots``, ``L_freespace``); the bridge, LLM, planner and the bridge-token slot head get no gradient."""

from __future__ import annotations

import pytest
import torch

from wild_drive.training.module import WildDriveModule


@pytest.fixture(scope="module")
def module(smoke_components):
    torch.manual_seed(0)
    components = smoke_components("freespace_head={name: cells}")
    built = WildDriveModule(components=components, phase=1, phase1_encoder_epochs=2)
    logged: list[str] = []
    built.log = lambda name, *args, **kwargs: logged.append(name)  # no fit loop here: keep what it would log
    built.logged = logged
    return built


@pytest.fixture(scope="module")
def batch(tiny_orc2p):
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset

    dataset = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl", freespace=True)
    return collate([dataset[0], dataset[len(dataset) - 1]])


def _reached(part) -> bool:
    return any(p.grad is not None and p.grad.abs().sum() > 0 for p in part.parameters())


def test_warmup_epochs_then_the_full_losses(module, at_epoch):
    seen = [(epoch, at_epoch(module, epoch).encoder_warmup()) for epoch in range(4)]
    assert seen == [(0, True), (1, True), (2, False), (3, False)]
    at_epoch(module, 0)


def test_warmup_step_trains_only_the_encoders_and_their_heads(module, batch, at_epoch):
    model = at_epoch(module, 1).model
    module.logged.clear()
    model.zero_grad()
    loss = module.training_step(batch, 0)
    loss.backward()
    assert set(module.logged) == {"train/loss_scene_slots", "train/loss_freespace", "train/loss"}
    for part in (model.camera_encoder, model.lidar_encoder, model.scene_slot_head, model.freespace_head):
        assert _reached(part)
    for part in (model.bridge, model.llm, model.planner, model.slot_head):
        assert not _reached(part)
    model.zero_grad()


def test_after_the_warmup_every_loss_trains(module, batch, at_epoch):
    model = at_epoch(module, 2).model
    module.logged.clear()
    model.zero_grad()
    module.training_step(batch, 0).backward()
    assert {"train/loss_text", "train/loss_waypoint", "train/loss_slots"} <= set(module.logged)
    for part in (model.bridge, model.llm, model.planner, model.slot_head):
        assert _reached(part)
    model.zero_grad()


def test_validation_in_the_warmup_reads_the_whole_model(module, batch, at_epoch):
    at_epoch(module, 0)
    module.logged.clear()
    with torch.no_grad():
        module.validation_step(batch, 0)
    assert "val/loss_text" in module.logged and "val/loss_waypoint" in module.logged


def test_phase_two_has_no_warmup(smoke_components, at_epoch):
    phase2 = WildDriveModule(components=smoke_components(), phase=2, phase1_encoder_epochs=2)
    assert not at_epoch(phase2, 0).encoder_warmup()


def test_warmup_needs_a_head_on_the_encoder_tokens(smoke_components, batch):
    components = smoke_components("scene_slot_head=null")
    with pytest.raises(ValueError, match="needs a scene_slot_head, a freespace_head or an obstacle_head"):
        WildDriveModule(components=components, phase=1, phase1_encoder_epochs=1)
    WildDriveModule(components=components, phase=1)  # without the warm-up the heads are optional
    with pytest.raises(ValueError, match="needs a scene_slot_head, a freespace_head or an obstacle_head"):
        WildDriveModule(components=components, phase=1).model.encoder_losses(batch)


def test_encoders_stay_as_the_warmup_left_them(smoke_components, batch, at_epoch):
    torch.manual_seed(0)
    components = smoke_components("freespace_head={name: cells}")
    frozen = WildDriveModule(components=components, phase=1, phase1_encoder_epochs=1, phase1_freeze_encoders=True)
    frozen.log = lambda *args, **kwargs: None
    model = frozen.model
    encoders = (model.camera_encoder, model.lidar_encoder)
    # the optimiser holds every phase-1 parameter (as configure_optimizers builds it, before any epoch starts)
    optimiser = torch.optim.AdamW(
        [p for p in frozen.parameters() if p.requires_grad], lr=1e-3, weight_decay=0.01, fused=True
    )
    for epoch, fixed in ((0, False), (1, True), (0, False)):  # back to 0: a resume into the warm-up trains them again
        at_epoch(frozen, epoch).on_train_epoch_start()
        frozen.train()
        assert frozen.encoders_fixed() == fixed
        assert all(e.training != fixed for e in encoders) and model.bridge.training
        before = {name: p.detach().clone() for name, p in frozen.named_parameters()}
        optimiser.zero_grad(set_to_none=True)
        frozen.training_step(batch, 0).backward()
        optimiser.step()
        assert all(_reached(e) != fixed for e in encoders)
        moved = {name for name, p in frozen.named_parameters() if not torch.equal(p, before[name])}
        encoder_moved = {n for n in moved if n.startswith(("model.camera_encoder.", "model.lidar_encoder."))}
        assert bool(encoder_moved) != fixed  # weight decay leaves fixed encoders alone too
        if fixed:  # everything else still trains on the fixed encoder tokens
            for part in (model.bridge, model.llm, model.planner, model.slot_head, model.scene_slot_head):
                assert _reached(part)
            assert any(n.startswith("model.bridge.") for n in moved)


def test_fixed_encoders_need_a_warmup(smoke_components, at_epoch):
    with pytest.raises(ValueError, match="phase1_freeze_encoders .* needs phase1_encoder_epochs >= 1"):
        WildDriveModule(components=smoke_components(), phase=1, phase1_freeze_encoders=True)
    phase2 = WildDriveModule(components=smoke_components(), phase=2, phase1_freeze_encoders=True)
    assert not at_epoch(phase2, 3).encoders_fixed()  # phase 2 freezes all but the router anyway
    phase2.on_train_epoch_start()
    assert {n for n, p in phase2.named_parameters() if p.requires_grad} == {
        n for n, p in phase2.named_parameters() if n.startswith("model.bridge.") and p.requires_grad
    }
    assert not any(p.requires_grad for e in phase2.encoders() for p in e.parameters())


def test_the_schedule_restart_needs_a_warmup(smoke_components):
    with pytest.raises(ValueError, match="phase1_restart_schedule .* needs phase1_encoder_epochs >= 1"):
        WildDriveModule(components=smoke_components(), phase=1, phase1_restart_schedule=True)


def test_the_schedule_restarts_where_the_warmup_ends(smoke_components, tiny_orc2p):
    import lightning as L

    from wild_drive.training.datamodule import ORC2PDataModule

    torch.manual_seed(0)
    built = WildDriveModule(
        components=smoke_components("freespace_head={name: cells}"),
        phase=1,
        phase1_encoder_epochs=1,
        phase1_restart_schedule=True,
        optimizer={"lr": 1e-3, "warmup_steps": 2},
    )
    rates = []
    built.on_train_batch_start = lambda batch, index: rates.append(built.trainer.optimizers[0].param_groups[0]["lr"])
    data = ORC2PDataModule(manifest_dir=str(tiny_orc2p / "orc2p"), batch_size=2, freespace=True)
    trainer = L.Trainer(
        max_epochs=2,
        limit_train_batches=4,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(built, datamodule=data)
    assert len(rates) == 8
    assert rates[3] < rates[4] == pytest.approx(rates[0])  # step 4, the first after the warm-up: the full rate again
