"""``trainer=ddp`` and ``trainer=fsdp`` compose into Lightning's strategies; FSDP's wrap unit is the LLM's decoder layer."""

from __future__ import annotations

from hydra.utils import instantiate
from omegaconf import OmegaConf


def test_ddp_config_is_lightnings_ddp_on_every_device(smoke_config):
    trainer = smoke_config("trainer=ddp").trainer
    assert trainer.strategy == "ddp_find_unused_parameters_true" and trainer.devices == "auto"
    assert (
        smoke_config("trainer=ddp", "trainer.num_nodes=4", "trainer.accumulate_grad_batches=2").trainer.num_nodes == 4
    )


def test_fsdp_wraps_each_decoder_layer_of_the_llm(smoke_config):
    from lightning.pytorch.strategies import FSDPStrategy

    from wild_drive import registry

    cfg = smoke_config("trainer=fsdp")
    strategy = instantiate(cfg.trainer.strategy)
    assert isinstance(strategy, FSDPStrategy) and cfg.trainer.precision == "bf16-mixed"
    policy = strategy.kwargs["auto_wrap_policy"]
    llm = registry.build("llm", OmegaConf.to_container(cfg.llm, resolve=True))
    wrapped = [m for m in llm.modules() if policy(module=m, recurse=False, nonwrapped_numel=0)]
    layers = list(llm.causal_lm.model.layers)  # the Qwen2ForCausalLM's decoder stack
    assert len(layers) == cfg.llm.num_layers
    # one unit per decoder layer: neither the embeddings, the head, nor a layer's own parts
    assert [id(m) for m in wrapped] == [id(m) for m in layers]
