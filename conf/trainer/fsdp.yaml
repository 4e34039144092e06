# Fully sharded data parallel: weights, gradients and optimiser states sharded over the devices, one FSDP unit per
# Qwen2 decoder layer (the LLM's building block; transformers' Qwen2DecoderLayer, the class of every LLM config here).
#   python -m wild_drive.train +experiment=wild_drive_3b trainer=fsdp trainer.devices=8
defaults:
  - default

devices: auto
precision: bf16-mixed
strategy:
  _target_: lightning.pytorch.strategies.FSDPStrategy
  auto_wrap_policy:
    _target_: torch.distributed.fsdp.wrap.ModuleWrapPolicy
    module_classes:
      - _target_: hydra.utils.get_class
        path: transformers.models.qwen2.modeling_qwen2.Qwen2DecoderLayer
  # LoRA freezes most weights: one unit mixes frozen and trainable parameters
  use_orig_params: true
  sharding_strategy: FULL_SHARD
  # full (not sharded) checkpoints, which eval / predict load on one device
  state_dict_type: full
# true on GPUs for the encoders' batch norms over the global batch (SyncBatchNorm is CUDA only)
sync_batchnorm: false
# machines, each with `devices` devices
num_nodes: 1
# optimiser step every N batches: an effective batch of data.batch_size x N x devices x num_nodes
accumulate_grad_batches: 1
