_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: auto
devices: 1
max_epochs: 10
# 32-true on the CPU: bf16-mixed made the tiny demo slower on 2 cores (876 s for 7 phase-1 epochs, ~610 s in
# 32-true); the GPU experiments (wild_drive_0_5b / 3b) set bf16-mixed
precision: 32-true
log_every_n_steps: 10
gradient_clip_val: 1.0
deterministic: false
