model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  # no "=" in file names: a path pasted into a Hydra override (ckpt=...) must parse
  filename: "epoch{epoch:03d}-step{step:06d}"
  auto_insert_metric_name: false
  save_last: true
  # last.ckpt is overwritten, never versioned: a run folder moved or copied elsewhere and resumed with
  # ckpt_path=last would otherwise write last-v1.ckpt, and the next resume would read the stale last.ckpt
  enable_version_counter: false
  save_top_k: 1
  monitor: val/loss
  mode: min
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
# one line per epoch with the step rate and an ETA when stdout is a log or a pipe (the rich bar draws on a terminal only)
line_progress:
  _target_: wild_drive.training.callbacks.LineProgress
  every_n_steps: 0
