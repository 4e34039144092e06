# SLURM jobs through submitit, one job per multirun configuration: one node of 8 GPUs, one task per GPU (what
# Lightning's DDP expects under SLURM; keep trainer.devices = tasks_per_node, trainer.num_nodes = nodes).
#   python -m wild_drive.train -m hydra/launcher=slurm hydra.launcher.partition=gpu trainer=ddp trainer.devices=8 ...
defaults:
  - submitit_slurm

partition: null
account: null
nodes: 1
gpus_per_node: 8
tasks_per_node: 8
cpus_per_task: 8
mem_gb: 480
# minutes
timeout_min: 1440
# resubmissions after a timeout (a resubmitted job resumes with ckpt_path=auto)
max_num_timeout: 0
