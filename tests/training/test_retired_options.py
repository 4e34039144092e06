"""A checkpoint written before an option left (docs/experiments.md, "Options that left") still loads where the option
had the value every run had; at another value the error names it."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.retired import RETIRED, without_retired

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def old_checkpoint(path, module, **bridge_options):
    """The checkpoint Lightning wrote for ``module`` before issue 40: its bridge options included the retired ones."""
    hparams = dict(module.hparams)
    hparams["components"] = {**hparams["components"], "bridge": {**hparams["components"]["bridge"], **bridge_options}}
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams}, path)
    return path


def test_a_checkpoint_with_the_retired_options_at_their_values_loads_with_its_weights(smoke_components, tmp_path):
    from wild_drive.training.checkpoint import module_from_checkpoint
    from wild_drive.training.module import WildDriveModule

    torch.manual_seed(0)
    module = WildDriveModule(components=smoke_components(), phase=1)
    assert module.hparams["components"]["bridge"]["name"] == "moroformer"
    path = old_checkpoint(tmp_path / "old.ckpt", module, **RETIRED[("bridge", "moroformer")])
    loaded, _ = module_from_checkpoint(path)
    assert "query_positions" not in loaded.hparams["components"]["bridge"]
    for key, value in module.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key


def test_only_the_named_component_loses_its_retired_options():
    components = {
        "bridge": {"name": "qformer", "dim": 64, "cross_attention_freq": 1, "hidden": 5},
        "planner": {"name": "gru", "hidden": 64},
    }
    out = without_retired(components)
    assert out == {"bridge": {"name": "qformer", "dim": 64, "hidden": 5}, "planner": {"name": "gru", "hidden": 64}}
    assert without_retired({"bridge": {"name": "moroformer", "proposal_tasks": ()}}) == {
        "bridge": {"name": "moroformer", "expert_windows": True, "self_attention": "task"}
    }
    with pytest.raises(ValueError, match=r"bridge 'qformer' has cross_attention_freq=2"):
        without_retired({"bridge": {"name": "qformer", "cross_attention_freq": 2}})
    with pytest.raises(
        ValueError, match=r"old.ckpt: bridge 'moroformer' has query_positions=True, an option that was removed"
    ):
        without_retired({"bridge": {"name": "moroformer", "query_positions": True}}, "checkpoint old.ckpt")


def test_a_checkpoint_from_before_the_literal_moroformer_loads_as_it_was_trained(smoke_components, tmp_path):
    """Its bridge options lack ``expert_windows`` and ``self_attention`` (added with the paper-literal defaults): it
    loads windowed with within-task self-attention, as it was trained; a checkpoint that names them keeps its own."""
    from wild_drive.training.checkpoint import module_from_checkpoint
    from wild_drive.training.module import WildDriveModule

    torch.manual_seed(0)
    module = WildDriveModule(components=smoke_components(), phase=1)
    new = tmp_path / "new.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, new)
    hparams = dict(module.hparams)
    bridge = {k: v for k, v in hparams["components"]["bridge"].items() if k not in ("expert_windows", "self_attention")}
    hparams["components"] = {**hparams["components"], "bridge": bridge}
    old = tmp_path / "old.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams}, old)
    loaded_old, _ = module_from_checkpoint(old)
    loaded_new, _ = module_from_checkpoint(new)
    assert loaded_old.model.bridge.expert_windows and loaded_old.model.bridge.self_attention == "task"
    assert loaded_old.model.bridge.self_mask is not None
    assert loaded_new.model.bridge.self_attention == module.model.bridge.self_attention
    assert loaded_new.model.bridge.expert_windows == module.model.bridge.expert_windows
