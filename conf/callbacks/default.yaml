model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  # no "=" in file names: a path pasted into a Hydra override (ckpt=...) must parse
  filename: "epoch{epoch:03d}-step{step:06d}"
  auto_insert_metric_name: false
  save_last: true
  save_top_k: 1
  monitor: val/loss
  mode: min
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
