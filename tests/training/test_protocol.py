"""One protocol for every row: an encoder stage shared by the rows (``encoders_from``), component weights drawn from
generators of their own, phase 2 only for a bridge with a router, and the shuffled-bridge evaluation."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.bridges.base import BridgeOutput
from wild_drive.training.model import WildDrive, swap_bridge_tokens
from wild_drive.training.module import WildDriveModule
from wild_drive.training.run import ENCODER_SIDE, load_encoder_stage, phase_epochs, phases_to_run


def _state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in module.state_dict().items()}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("bridge, phases", [("moroformer_tiny", [1, 2]), ("qformer_tiny", [1]), ("mlp", [1])])
def test_phase_two_only_for_a_bridge_with_a_router(smoke_config, bridge, phases):
    assert phases_to_run(smoke_config(f"bridge={bridge}")) == phases
    assert phases_to_run(smoke_config("~llm")) == [1]  # a classical planner: no bridge at all


def test_an_encoder_stage_is_the_warmup_and_the_rows_train_the_rest(smoke_config):
    stage = smoke_config("phase=encoders", "phase.phase1_encoder_epochs=3", "trainer.max_epochs=5")
    assert phases_to_run(stage) == [1] and phase_epochs(stage, 1) == 3
    row = smoke_config("encoders_from=somewhere.ckpt", "phase.phase1_encoder_epochs=3", "trainer.max_epochs=5")
    assert phase_epochs(row, 1) == 2 and phase_epochs(row, 2) == 1  # 5 epochs less the 3 the stage trained
    with pytest.raises(ValueError, match="epochs left"):
        phase_epochs(smoke_config("encoders_from=x.ckpt", "phase.phase1_encoder_epochs=5", "trainer.max_epochs=5"), 1)


def test_each_component_draws_its_weights_whatever_the_others_are(smoke_components):
    torch.manual_seed(7)
    gru = WildDrive(**smoke_components())
    torch.manual_seed(7)
    other = WildDrive(**smoke_components("planner=mtp", "bridge=qformer_tiny"))
    for name in ("llm", "lidar_encoder", "camera_encoder", "slot_head", "scene_slot_head"):
        assert _same(_state(getattr(gru, name)), _state(getattr(other, name))), name
    torch.manual_seed(8)
    assert not _same(_state(gru.llm), _state(WildDrive(**smoke_components()).llm))  # the run's seed still counts


def test_a_row_starts_from_the_stages_encoders_and_its_own_bridge(smoke_components, tmp_path):
    torch.manual_seed(0)
    stage = WildDriveModule(components=smoke_components(), phase=1)
    with torch.no_grad():  # encoders unlike any fresh draw
        for kind in ENCODER_SIDE:
            for p in getattr(stage.model, kind).parameters() if getattr(stage.model, kind) is not None else ():
                p.add_(torch.randn_like(p))
    path = tmp_path / "stage.ckpt"
    torch.save({"state_dict": stage.state_dict(), "hyper_parameters": dict(stage.hparams)}, path)

    torch.manual_seed(1)
    row = WildDriveModule(
        components=smoke_components("bridge=qformer_tiny"),
        phase=1,
        phase1_freeze_encoders=True,
        phase1_encoders_given=True,
    )
    fresh_bridge = _state(row.model.bridge)
    load_encoder_stage(row, str(path))
    for kind in ENCODER_SIDE:
        if getattr(stage.model, kind) is not None:
            assert _same(_state(getattr(row.model, kind)), _state(getattr(stage.model, kind))), kind
    assert _same(_state(row.model.bridge), fresh_bridge)
    assert row.encoders_fixed()  # from the first epoch: no warm-up of its own

    other = WildDriveModule(components=smoke_components("+scene_slot_head.positions=true"), phase=1)
    with pytest.raises(ValueError, match="scene_slot_head"):  # another head than the stage trained
        load_encoder_stage(other, str(path))
    headless = WildDriveModule(components=smoke_components("scene_slot_head=null"), phase=1)
    load_encoder_stage(headless, str(path))  # a row that leaves the head out still takes the stage's encoders
    for kind in ("camera_encoder", "lidar_encoder"):
        assert _same(_state(getattr(headless.model, kind)), _state(getattr(stage.model, kind))), kind
    with pytest.raises(FileNotFoundError, match="phase=encoders"):
        load_encoder_stage(row, str(tmp_path / "missing.ckpt"))
    with pytest.raises(ValueError, match="no warm-up of its own"):
        WildDriveModule(components=smoke_components(), phase=1, phase1_encoders_given=True)


def test_shuffled_bridge_tokens_are_another_samples():
    tokens = torch.arange(6 * 2 * 3, dtype=torch.float32).view(6, 2, 3)
    mask = torch.tensor([[True, False]] * 5 + [[True, True]])
    swapped = swap_bridge_tokens(BridgeOutput(tokens=tokens, mask=mask))
    for i in range(6):  # half a batch away: i reads (i + 3) mod 6
        assert torch.equal(swapped.tokens[i], tokens[(i + 3) % 6]) and torch.equal(swapped.mask[i], mask[(i + 3) % 6])
    with pytest.raises(ValueError, match="batches of 2"):
        swap_bridge_tokens(BridgeOutput(tokens=tokens[:1], mask=mask[:1]))
