"""What each phase trains, built from the real smoke configuration (in-process, no data needed)."""

from __future__ import annotations

import pytest

from wild_drive.training.module import WildDriveModule


@pytest.fixture(scope="module")
def components(smoke_components):
    return smoke_components()


def _trainable(module) -> set[str]:
    return {name for name, p in module.named_parameters() if p.requires_grad}


def test_phase_one_trains_llm_bridge_planner_and_encoders(components):
    module = WildDriveModule(components=components, phase=1)
    trainable = _trainable(module)
    parts = (
        "model.llm.",
        "model.bridge.",
        "model.planner.",
        "model.lidar_encoder.",
        "model.camera_encoder.",
        "model.slot_head.",
        "model.scene_slot_head.",
    )
    for part in parts:
        assert any(name.startswith(part) for name in trainable), f"phase 1 trains nothing under {part}"
    # the tiny LLM trains from scratch: its (tied) embedding too
    assert any("embed_tokens" in name for name in trainable)


def test_phase_two_trains_only_the_router(components):
    module = WildDriveModule(components=components, phase=2)
    router = {id(p) for p in module.model.bridge.router_parameters()}
    trainable = [p for p in module.parameters() if p.requires_grad]
    assert trainable and all(id(p) in router for p in trainable)
    assert module.model.bridge.routing == "hard"
    module.train()
    assert not any(m.training for m in module.model.modules())  # frozen parts stay in eval mode


def test_phase_two_needs_a_router(components):
    with pytest.raises(ValueError, match="this bridge has none"):
        WildDriveModule(components={**components, "bridge": {"name": "qformer", "dim": 32, "num_queries": 8}}, phase=2)


def test_routing_per_phase_and_stage(components):
    phase1, phase2 = WildDriveModule(components=components, phase=1), WildDriveModule(components=components, phase=2)
    assert phase1.routing == {"train": "all", "eval": "all"}  # the paper's phase 1: every expert stacked
    assert phase2.routing == {"train": "hard", "eval": "hard"}
    sampled = WildDriveModule(components=components, phase=1, phase1_train_routing="sampled")
    assert sampled.routing == {"train": "sampled", "eval": "all"}
    end_to_end = WildDriveModule(components=components, phase=1, phase1_train_routing="gumbel")
    assert end_to_end.routing == {"train": "gumbel", "eval": "hard"}  # a router trained in phase 1 is read routed


def test_phase_one_may_start_stacked_then_sample(components):
    """phase1_stacked_epochs: "all" in the first epochs, then the configured training routing; phase 2 ignores it."""
    import lightning as L

    module = WildDriveModule(components=components, phase=1, phase1_stacked_epochs=2, phase1_train_routing="sampled")
    trainer = L.Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    module.trainer = trainer
    seen = []
    for epoch in range(4):
        trainer.fit_loop.epoch_progress.current.completed = epoch  # what Lightning's current_epoch reads
        seen.append((module.current_epoch, module.train_routing()))
    assert seen == [(0, "all"), (1, "all"), (2, "sampled"), (3, "sampled")]
    assert WildDriveModule(components=components, phase=2, phase1_stacked_epochs=2).train_routing() == "hard"


@pytest.mark.parametrize("precision", ["32-true", "bf16-mixed"])
def test_a_clipped_step_runs_in_each_precision(components, tiny_orc2p, precision):
    # bf16-mixed is what the 0.5B / 3B experiments train in; Lightning refuses gradient clipping with a fused
    # optimiser there, so the module must not build one
    import lightning as L
    import torch

    from wild_drive.training.datamodule import ORC2PDataModule

    module = WildDriveModule(components=components, phase=1)
    data = ORC2PDataModule(manifest_dir=str(tiny_orc2p / "orc2p"), batch_size=2)
    trainer = L.Trainer(
        max_steps=1,
        limit_val_batches=0,
        precision=precision,
        gradient_clip_val=1.0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    before = module.model.planner.state_dict()
    before = {k: v.clone() for k, v in before.items()}
    trainer.fit(module, datamodule=data)
    assert trainer.global_step == 1
    assert any(not torch.equal(v, module.model.planner.state_dict()[k]) for k, v in before.items())
    fused = trainer.optimizers[0].defaults["fused"]
    assert fused == (precision == "32-true")


def test_one_rate_for_all_by_default(components):
    module = WildDriveModule(components=components, phase=1, optimizer={"lr": 1e-3})
    groups = module.parameter_groups()
    assert len(groups) == 1 and groups[0]["lr"] == 1e-3
    assert {id(p) for p in groups[0]["params"]} == {id(p) for p in module.parameters() if p.requires_grad}


def test_lr_scale_gives_each_group_its_rate(components):
    module = WildDriveModule(
        components=components, phase=1, optimizer={"lr": 1e-3, "lr_scale": {"llm": 3.0, "bridge": 0.5}}
    )
    groups = module.parameter_groups()
    rates = {g["name"]: g["lr"] for g in groups}
    assert rates["llm"] == pytest.approx(3e-3) and rates["bridge"] == pytest.approx(5e-4)
    assert rates["planner"] == pytest.approx(1e-3) and rates["lidar_encoder"] == pytest.approx(1e-3)
    placed = [id(p) for g in groups for p in g["params"]]
    assert len(placed) == len(set(placed))  # no parameter in two groups
    assert set(placed) == {id(p) for p in module.parameters() if p.requires_grad}
    llm = {id(p) for p in module.model.llm.parameters() if p.requires_grad}
    assert {id(p) for p in next(g for g in groups if g["name"] == "llm")["params"]} == llm


def test_lr_scale_names_what_it_does_not_know(components):
    with pytest.raises(ValueError, match=r"lr_scale names \['llm'\], which phase 2 does not train .*'router'"):
        WildDriveModule(components=components, phase=2, optimizer={"lr_scale": {"llm": 2.0}})
    for factor in (0.0, -1.0, "fast"):
        with pytest.raises(ValueError, match="must be positive numbers"):
            WildDriveModule(components=components, phase=1, optimizer={"lr_scale": {"llm": factor}})


def test_lr_scale_holds_through_the_schedule(components, tiny_orc2p):
    import lightning as L

    from wild_drive.training.datamodule import ORC2PDataModule

    module = WildDriveModule(
        components=components, phase=1, optimizer={"lr": 1e-3, "warmup_steps": 4, "lr_scale": {"llm": 4.0}}
    )
    data = ORC2PDataModule(manifest_dir=str(tiny_orc2p / "orc2p"), batch_size=2)
    trainer = L.Trainer(
        max_steps=2,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=data)
    rates = {g["name"]: g["lr"] for g in trainer.optimizers[0].param_groups}
    assert rates["llm"] == pytest.approx(4 * rates["bridge"]) and rates["bridge"] < 1e-3  # warm-up / decay on both
