# @package _global_
# The CPU default (README demo): tiny camera CNN, VoxelNet (small), MoRo-Former (tiny: 4 queries a task, every query a
# token), qwen2_tiny, GRU, plus the auxiliary slot head (L_slots) that a randomly initialised LLM needs at this budget,
# the dense obstacle targets (L_obstacle, L_roles) and the mirror augmentation (none of them in the paper).
# Trains phase 1 then phase 2 on the synthetic mini world:
#   python -m wild_drive.train +experiment=wild_drive_tiny
defaults:
  - override /camera_encoder: tiny
  - override /lidar_encoder: voxelnet_small
  - override /bridge: moroformer_tiny
  - override /llm: qwen2_tiny
  - override /planner: gru
  - override /slot_head: attention_pool
  - override /phase: two_phase

task_name: wild_drive_tiny
model_dim: 128
# a second slot head on the fused encoder tokens (L_scene_slots): the encoders learn the scene before the
# bridge passes it on (make demo, same recipe otherwise: mean slot accuracy 46.9 -> 49.4, weather 67.4 -> 80.6,
# illumination 70.8 -> 91.0, FDE@10s 10.99 -> 11.23 m)
# Today it also reads where each token lies (positions) and writes the LLM's slot tokens (llm_tokens, not in the paper):
# one token per slot, its argmax value's learned embedding (hard_tokens), appended after the bridge's tokens; in
# training the true value's (token_teacher_forcing 1.0), so the LLM learns to put into words what the head read, as
# it does not learn to read the local slots out of the bridge tokens within this budget (docs/tiny-recipe.md, "The captions copy a
# perception head"). With the 12-epoch encoder warm-up, the encoders fixed after it and the restarted schedule below
# (and `obstacle_head.name=cells`; with today's cells_roles see obstacle_head below),
# CPU with AMX, seeds 0 / 1 / 2 / 3: 72.5 / 73.6 / 73.8 / 71.9 % mean slot accuracy, FDE@10s 9.24 / 9.74 / 7.59 / 7.89 m,
# direction 63.2 / 52.8 / 72.9 / 68.1 %, distance 77.1 / 77.1 / 74.3 / 67.4 %, action 71.5 / 72.9 / 79.2 / 77.1 %.
# With 6 warm-up epochs and the
# encoders training on (`phase.phase1_encoder_epochs=6 phase.phase1_freeze_encoders=false trainer.max_epochs=13`):
# 71.1 / 65.9 / 67.4 %, 8.94 / 11.20 / 8.72 m, direction 59.7 / 53.5 / 59.7 %, action 68.8 / 79.2 / 80.6 %; the recipe
# before the slot tokens: 65.6 / 58.5 / 59.2 %, 8.96 / 9.48 / 10.26 m, direction 45.8 / 47.9 / 46.5 %, action
# 68.8 / 69.4 / 68.1 %. Not adopted (seed 0, 6 warm-up epochs): `+scene_slot_head.word_tokens=true` (each value's
# token the LLM's embedding of its caption words plus a learned offset, code not kept): 68.3 % / 12.66 m.
scene_slot_head: {name: attention_pool, positions: true, llm_tokens: true, hard_tokens: true, token_teacher_forcing: 1.0}
# This recipe, `python -m wild_drive.demo --data-dir data6 --run-dir logs/NAME [seed=1]` on a 2-core CPU without AMX
# (384 x 3 s mini world, 48 test sequences): seed 0: 63.1 % mean slot accuracy, FDE@10s 8.48 m, availability 61.1,
# free space 68.1, terrain 58.3, difficulty 59.0 % (all four above the majority), training 1960 s; seed 1: 61.9 % / 8.87 m,
# availability 75.0, free space 68.8, terrain 32.6, difficulty 36.8 % (docs/tiny-recipe.md). Both with the exact text loss; with qwen2_tiny's
# head_skip_below 0.01 since: 63.3 / 61.8 %, 8.52 / 8.80 m (conf/llm/qwen2_tiny.yaml).
# On a 2-core CPU with AMX (bf16 LM head and BEV CNN; `make demo` on a fresh clone, 22.7 min in all (22.2 since;
# docs/tiny-recipe.md), training 843 s with one router epoch): seed 0: 65.6 % / 8.96 m, terrain 67.4, difficulty 61.8 %; seed 1: 58.5 % / 9.48 m, terrain
# 20.1, difficulty 31.2 % (below the majority), availability 64.6, free space 69.4 % (docs/tiny-recipe.md).
# Seed 2 there: 59.2 % / 10.26 m, terrain 44.4, difficulty 50.7 %, availability and free space at the majority (42.4 / 62.5).
# The recipe before it (no obstacle head, no mirror, 8 queries a task pooled into 2 tokens) on that CPU: 55.8 % /
# 10.66 m, terrain 76.4, availability 42.4 (the majority). Measurements of that earlier recipe and its variants:
# Measured on `make demo` (384 x 3 s mini world, 48 test sequences; that recipe: 60.7 / 57.8 % mean slot
# accuracy with seeds 0 / 1, FDE@10s 10.14 / 11.57 m, terrain 66.7 / 69.4 % against 29.2 % for the majority,
# training 747 s; 59.1 / 59.2 %, 10.09 / 10.29 m, 787 s before the in-place bf16 LM-head tiles and the bf16 BEV
# CNN of 96ba5c1; `trainer.max_epochs=10` on that faster step, 847 s: 63.5 / 55.9 %, 11.21 / 10.23 m, not adopted;
# `data.batch_size=12` (768 phase-1 steps, 732 s, seed 0): 58.1 % / 10.59 m, obstacle 5.6 / direction 27.8 %, not adopted;
# not adopted there: `+scene_slot_head.positions=true` 57.9 % / 10.13 m, availability 42.4 = the majority;
# `+freespace_head={name: cells}` (L_freespace on the gt_image masks) 60.9 % / 10.12 m, with `bridge.dim=128`
# 57.6 % / 10.36 m, with `bridge.expert_layers=2` 62.3 % / 10.29 m (and `phase.settings.phase1.loss_weights.slots=3.0`:
# 64.1 % / 10.19 m, terrain 83.3): in all four the captions answer
# availability, free space, direction and distance with the majority, although with the free-space head the
# slot head on the encoder tokens reads them above it, e.g. availability 57.6 %, direction 60.4 %).
# With that last recipe, `phase.phase1_encoder_epochs=3 trainer.max_epochs=11` (three epochs of encoder warm-up on
# L_scene_slots + L_freespace, then the 8 of before): 64.5 % / 10.51 m (weather 100.0, terrain 87.5, difficulty 72.9;
# training 850 s), with seed=1 50.5 % / 9.57 m (terrain, difficulty at the majority), local slots at the majority;
# adding `bridge.located_tasks=[drivable,terrain,obstacle,suggestion] bridge.expert_windows=true`: 61.8 % / 11.53 m;
# queries, group embeddings and compression seeds drawn at std 1 instead of 0.02 (not kept): 43.3 % / 10.19 m, every
# slot at the majority. benchmarks/head_reading.py: the queries of a task vary together (query collapse 1.000 on
# every task of the default run, 0.94-0.99 with std-1 queries; 0.55-0.63 for the located tasks with expert_windows,
# whose bridge tokens still read the local slots at the majority).
# `bridge.compression=ordered bridge.expert_windows=true bridge.located_tasks=[drivable,terrain,obstacle,suggestion]`
# (the queries flattened in order instead of the seeds' weighted sum): seeds 0 / 1: 55.6 / 49.3 % / 10.27 / 10.29 m,
# terrain 29.2 / 43.1 % in the captions although the slot head reads 81.9 / 71.5 % off the bridge tokens; with
# `slot_head.task_aligned=true` as well (seed 0): 47.2 % / 10.44 m; not adopted.
# `+freespace_head={name: cells} +scene_slot_head.positions=true phase.settings.phase1.loss_weights.scene_slots=3.0`
# (seed 0): 56.6 % / 10.19 m; its encoder tokens read availability 54.2, obstacle 25.0, direction 54.9, distance 78.5,
# action 72.2 % (head_reading.py), its bridge tokens 38.9 / 14.6 / 47.9 / 75.0 / 69.4 (the majority), and a fresh bridge
# on those encoders (bridge_reading.py, 600 steps) 41.7 / 19.4 / 47.9 / 75.0 / 69.4: the bridge does not pass them on.
# Fitting the training split from the default run's frozen encoders (bridge_reading.py --eval-split training --steps
# 800): this bridge answers one constant on availability, free space, direction and distance (49.0 / 63.9 / 51.3 /
# 74.7 %, the majority), also with compressed_tokens=8, compression=ordered, expert_layers=2 or heads=1, while
# bridge=qformer_tiny fits 58.2 / 66.5 / 55.2 / 75.6 % (obstacle 29.0 against 21.7) from the same tokens, and neither
# generalises it: the full qformer_tiny run (seed 0, CPU without AMX) answers 61.6 % / 10.50 m with the local slots at
# or below the majority, its own slot heads read them at the majority on the test split (docs/tiny-recipe.md).
# `phase.settings.phase1.optimizer.lr_scale={llm: 3.0}` (the LLM at 3e-3, the rest at 1e-3), seed 0, on a 2-core
# CPU without AMX (float32 kernels; the default there: 55.8 % / 10.66 m): 60.1 % / 11.73 m, illumination 100.0,
# availability / free space / action at the majority, direction 35.4, distance 52.8 (below it): within the
# seeds' spread, not adopted.
# Today's recipe with it, seed 1, CPU with AMX (the seed whose captions miss the terrain: 20.1 %, 58.5 % mean): 60.8 % /
# 9.20 m, terrain 26.4, difficulty 39.6 % (still below the majority), distance 75.7 %: not adopted. That seed's LLM
# misses the terrain on the training split too (28.0 %, `python -m wild_drive.eval split=training`; seed 0: 69.0 %)
# while the slot head reads it off the same bridge tokens at 54.9 % on the test split (`benchmarks/head_reading.py`).
# `slot_head=lexical_pool` (values scored by the LLM's word embeddings), seed 1, CPU with AMX: 59.6 % / 9.07 m, terrain
# 33.3, difficulty 42.4, direction 41.7, distance 60.4 %; seed 0: 62.5 % / 11.23 m (this recipe: 65.6 % / 8.96 m): not adopted
# (conf/slot_head/lexical_pool.yaml).
# `phase.settings.phase1.loss_weights.text=3.0`, seed 0, CPU with AMX: 56.3 % / 8.60 m, terrain 31.9, action 52.8 %: not adopted.
# `+scene_slot_head.positions=true` on this recipe, seed 0, CPU with AMX: 59.1 % / 10.30 m; its heads still do not tell
# left from right (docs/tiny-recipe.md): not adopted.
# Seed 0, CPU with AMX, not adopted (docs/tiny-recipe.md): `llm.num_heads=8 llm.num_kv_heads=4` 61.7 % / 10.75 m; `slot_head.llm_tokens=true`
# (the slot head's per-slot tokens appended for the LLM) 58.8 % / 9.32 m, terrain 30.6 %; `+phase.settings.phase1.loss_weights.obstacle=3.0`
# 58.0 % / 8.91 m, terrain 36.1 %; `phase.settings.phase1.optimizer.lr_scale={llm: 3.0}` 58.0 % / 10.89 m, terrain 43.8 %.
# Encoders kept fixed after a 4-epoch warm-up (`phase.phase1_encoder_epochs=4 phase.phase1_freeze_encoders=true
# trainer.max_epochs=12` with the free-space head, two expert layers and slot weight 3), seeds 0 / 1 / 2: 66.5 / 58.8 /
# 60.0 %, FDE@10s 10.93 / 10.06 / 10.14 m, availability 50.0 / 48.6 / 38.9 (majority 42.4), training 929 / 855 s
# (seed 2 shared the cores); 4 + 7 epochs: 55.8 % / 12.40 m. Not adopted: within the seeds' spread, and over the
# budget. Its slot head on the bridge tokens reads 66.9 / 66.9 / 66.7 % mean (head_reading.py, phase 1): the
# captions' spread comes from the LLM reading those tokens (seed 1: terrain 81.9 % on the tokens, 34.0 % in the
# captions; seed 2: weather 96.5 -> 74.3 %); benchmarks/caption_reading.py (the LLM's teacher-forced reading of those
# tokens): terrain 33.3 % (seed 1), weather 75.0 % (seed 2), the same as the greedy captions: lost in reading.
# Seed 1 resumed for 4 more epochs (trainer.max_epochs=16, phase 1 only): terrain 34.0 -> 71.5 %, mean 58.1 -> 63.6 %,
# FDE@10s 9.57 -> 8.06 m (phase-1 checkpoints, stacked layout): the LLM's reading is limited by the step budget.
# Twice the training scenes (a world with `splits.training=768`, `trainer.max_epochs=4` for the same 576 steps), seed 0,
# CPU without AMX: 54.2 % / 10.05 m, weather 95.8, terrain 79.2, but obstacle 8.3, direction 9.0, distance 10.4 % (docs/tiny-recipe.md).
# `obstacle_head={name: cells}` (L_obstacle: the labelled obstacle's BEV cell), seed 0, CPU without AMX: 56.3 % / 10.42 m,
# availability 59.0, free space 68.1 (both above the majority in the captions), terrain 34.0; with
# `data.augmentations=[mirror]` as well: 55.1 % / 8.74 m, availability 57.6, free space 68.1, terrain 38.2 (docs/tiny-recipe.md).
# The same with seed=1: 55.4 % / 9.92 m, availability 52.1, terrain 28.5; obstacle weight 0.3: 53.5 % / 10.24 m, availability
# at the majority; with `bridge.expert_layers=2` and slot weight 3: 56.1 % / 12.25 m, availability 63.9, terrain 29.9. In all
# of them the bridge tokens lose the terrain (head_reading.py: 24-35 % against 81 % in the default run; docs/tiny-recipe.md).
# The figures below are from the earlier 192 x 3 s world (16 epochs, the same 576 steps), where that recipe gave
# 57.9 % mean slot accuracy, FDE@10s 10.23 m, obstacle class 18.8 % against 9.7 % for the majority; the
# earlier 11 epochs at lr 2e-3, which cost the same time before the tiled LM-head loss: 58.1 % / 10.13 m
# (57.2 % / 13.48 m with the tiled loss, 528 s of training instead of 749 s); 16 epochs at lr 2e-3: 56.5 % / 10.83 m)
# and not adopted: `+scene_slot_head.positions=true` 56.7 % / 10.61 m on that recipe (availability 51.4 % against
# the majority's 42.4; illumination 81.9, distance 67.4; with seed=1: 54.7 % / 12.21 m, availability 33.3), 57.8 % / 12.80 m
# on the 11-epoch one (its head on the encoder tokens reads availability 58 % and free space 67 % against
# 44 % / 60 % without, the captions do not follow); `data.augmentations=[mirror]` 56.6 % / 12.57 m; `bridge.expert_windows=true` 55.9 % / 10.15 m;
# `bridge.dim=128` 51.5 % / 13.29 m; 16 epochs at lr 2e-3 with `+scene_slot_head.positions=true
# bridge.compressed_tokens=4` 53.2 % / 10.62 m; `bridge.located_tasks=[drivable,terrain,obstacle,suggestion]
# bridge.expert_windows=true bridge.query_positions=true` 56.5 % / 12.39 m, availability 37.5 (each figure is one run;
# runs of one recipe differ by a few points).
# L_obstacle: the labelled obstacle's LiDAR BEV cell (the synthetic world's labels/; frames without one add nothing), and
# L_roles (`cells_roles`): each BEV cell's obstacle role, none / corridor / beside / off, from labels/'s obstacles_ahead,
# every obstacle in view and not only the chosen one. Seeds 0 / 1 / 2 / 3 on the CPU with AMX, against `cells` alone:
# mean slot accuracy 71.9 / 71.7 / 74.8 / 74.3 % (72.5 / 73.6 / 73.8 / 71.9), distance 76.4 / 74.3 / 75.0 / 78.5 %
# (77.1 / 77.1 / 74.3 / 67.4; majority 75.0), obstacle 33.3 / 21.5 / 37.5 / 18.8 % (18.8 / 38.9 / 32.6 / 14.6; majority
# 14.6), FDE@10s 9.43 / 12.92 / 7.49 / 9.47 m (9.24 / 9.74 / 7.59 / 7.89): the same mean, the obstacle slots' worst
# seed nearer the majority (docs/tiny-recipe.md)
obstacle_head: {name: cells_roles}
data:
  batch_size: 16
  augmentations: [mirror]   # the training scenes reflected left <-> right, answers swapped with them
  cache_frames: true        # the frames decoded once (380 MiB), not again in every epoch
trainer:
  # 12 + 7 epochs of 72 phase-1 steps on the mini world's 1152 training frames (384 sequences): 864 warm-up steps
  # (the encoders and their heads only, 0.24 s each), then 504 steps of the whole model with the encoders fixed
  # (`benchmarks/bench_train_step.py`; training 780 s in a fresh clone's `make demo` (seed 0) with cells_roles, 718 s with
  # cells alone, 780 / 714 s with its seeds 1 / 2, on the CPU with AMX, against 770 s for 6 + 7 epochs with the encoders
  # training on)
  max_epochs: 19
phase:
  # the encoder warm-up (L_scene_slots, L_obstacle): the head that writes the slot tokens first learns the scene from
  # the encoders alone; then the learning-rate schedule starts again for the bridge, LLM and planner. Without the
  # restart the LLM did not learn to copy the slot tokens within its 504 steps (6 warm-up epochs, seed 0: 61.1 %, terrain
  # 38.2 % in the captions against 86.8 % in the head; text CE with the true values' tokens 0.291, with the head's own
  # 0.314, against 0.064 / 0.239 with the restart: benchmarks/slot_token_copy.py --split training)
  # (8 warm-up epochs and 6 of the whole model, encoders training on, `phase.phase1_encoder_epochs=8 trainer.max_epochs=14
  # phase.phase1_freeze_encoders=false`, seed 0: 65.3 %, FDE@10s 16.83 m, direction 48.6 %: not adopted)
  # The encoders' heads learn the local slots with more steps (benchmarks/slot_ceiling.py --steps 2000 --obstacle 1.0
  # 'data.augmentations=[mirror]': direction 58.3 % at step 800, 75.7 % at 2000; availability 53.5 -> 75.7 %), and fixed
  # encoders make the whole model's steps cheaper, so the warm-up is twice as long and the encoders stay as it left them
  # (the heads on them train on): the head the captions copy reads 73.1 / 76.2 / 75.1 / 75.5 % with seeds 0 / 1 / 2 / 3
  # (benchmarks/head_reading.py), against 72.2 / 73.1 / 71.9 % with seeds 0 to 2 before.
  phase1_encoder_epochs: 12
  phase1_freeze_encoders: true
  phase1_restart_schedule: true
  settings:
    phase1:
      # everything trains from scratch at this size: a higher learning rate than LoRA fine-tuning
      optimizer: {lr: 1.0e-3, weight_decay: 0.01, warmup_steps: 20}
      # L_waypoint is a squared error in m^2 (~20 early on): at weight 1 its gradient swamps L_text in
      # the shared LLM and the captions stall at the unigram plateau (text CE 3.3 after 60 steps, against
      # 0.7 without it). Adam keeps the planner's own step size.
      # Weight 0.005 (0.02 before): once the captions' template is learned, L_waypoint at 0.02 gives the LLM a larger
      # gradient than L_text does (its norm on the LLM's parameters 0.23-0.83 against 0.12-0.19 at the end of phase 1,
      # three training batches, seed 0), and the LLM learns to put only some of the slot tokens into words: given the
      # true values' tokens, its captions say the obstacle class at 65.3 % on the test split (50.0 % on training
      # batches) and every other slot at 93-100 % (`benchmarks/slot_token_copy.py --ckpt RUN/train/phase2/checkpoints/
      # last.ckpt --data-dir data --captions --batches 9`). At 0.005 they say every slot at 98.6-100 % (seed 0), and the captions
      # follow the head that writes the tokens (seed 0, CPU without AMX, `python -m wild_drive.demo`: 75.6 % mean slot
      # accuracy against 74.0 %, obstacle 38.9 against 29.2 %, distance 79.2 against 77.8 %, FDE@10s 10.19 against
      # 8.89 m; seed 1: 74.3 against 73.9 %, the class 35.4 against 40.3 %, distance 75.0 against 74.3 %, FDE@10s 9.16
      # against 9.21 m; given the true tokens its captions say the class at 85.4 against 64.6 %, availability at 100.0
      # against 80.6 %, the rest at 97.9-100 %; at 0.005 seeds 2 / 3: 76.0 / 75.1 %, the class 45.1 / 23.6, distance
      # 74.3 / 75.0, free space 68.1 / 70.8 %, FDE@10s 8.85 / 9.54 m).
      # Not adopted, seed 0, the same CPU: without the slot head on the bridge tokens (`slot_head.name=null`: 58.3 %,
      # weather 41.7, illumination 34.0 %, copied from the true tokens at 41.7 / 34.0 %), and hiding a sample's bridge
      # tokens from the LLM with probability 0.5 in training at weight 0.02 (code not kept: 72.6 %, the obstacle class
      # copied at 84.7 %, illumination and terrain at 82.6 / 77.1 %).
      # L_slots: without it the bridge tokens stay sample-independent within this budget (250 phase-1
      # steps on the mini world: shuffling the bridge tokens across the batch leaves the validation text
      # CE unchanged, 0.309 / 0.309, and the captions are the majority answers, 34 % mean slot accuracy);
      # with it the tokens carry the scene (CE 0.275 real / 0.301 shuffled, 40 %, weather 25 -> 75 %).
      loss_weights: {text: 1.0, waypoint: 0.005, slots: 1.0, scene_slots: 1.0}
    # One router epoch (two_phase's default is 3): the router reads the availability label at 100 % on its
    # training batches by step 20 of 72, and on the validation split (modality drop on) after the epoch. The
    # seed-1 run's phase 1 (CPU with AMX) with 1 router epoch (25 s) and with 3 (~70 s) gives the same
    # test-split metrics: clean 58.5 % / 9.48 m, camera_blackout 43.6 % / 10.45 m (all LiDAR-routed),
    # lidar_failure 53.8 % / 12.10 m (all camera-routed).
    phase2:
      max_epochs: 1
