# Offline by default: no account needed; `wandb sync` uploads later.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: wild-drive
  name: ${task_name}
  save_dir: ${paths.output_dir}
  offline: true
