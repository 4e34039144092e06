model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  save_last: true
  save_top_k: 1
  monitor: val/loss
  mode: min
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
