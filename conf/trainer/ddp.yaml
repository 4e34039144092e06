# Data-parallel training (one process per device, gradients all-reduced; gloo on CPUs, NCCL on GPUs).
#   python -m wild_drive.train +experiment=wild_drive_0_5b trainer=ddp trainer.devices=8 [trainer.num_nodes=N]
defaults:
  - default

# every device of the machine; set a count (trainer.devices=2) to use fewer
devices: auto
# a modality-dropped batch leaves the dropped encoder without gradients, so DDP must not wait for them
strategy: ddp_find_unused_parameters_true
# true on GPUs for the encoders' batch norms over the global batch (SyncBatchNorm is CUDA only)
sync_batchnorm: false
# machines, each with `devices` devices
num_nodes: 1
# optimiser step every N batches: an effective batch of data.batch_size x N x devices x num_nodes
accumulate_grad_batches: 1
