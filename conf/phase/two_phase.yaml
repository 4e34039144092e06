# Phase 1 (all experts, stacked; L_text + L_waypoint) then phase 2 (router only, sensor drop; L_route).
phases: [1, 2]
# MoRo-Former's routing in phase-1 training steps: "all" (the paper: every expert, stacked) or "sampled" (stacked or
# single-expert layouts; not in the paper)
phase1_train_routing: all
# phase-1 epochs trained stacked ("all") after the encoder warm-up, before phase1_train_routing takes over (0: none)
phase1_stacked_epochs: 0
# phase-1 epochs at the start in which only the heads on the encoder tokens (scene_slot_head, freespace_head, obstacle_head) train
# the encoders; the bridge, LLM and planner wait (not in the paper; 0: none). They count in max_epochs.
phase1_encoder_epochs: 0
# keep the encoders as the warm-up left them for the rest of phase 1 (no gradient, eval mode; not in the paper)
phase1_freeze_encoders: false
# start the learning-rate schedule (linear warm-up, cosine to 10 %) again when the encoder warm-up ends, so the bridge,
# LLM and planner start at the full rate (not in the paper; false: one schedule over all of phase 1)
phase1_restart_schedule: false
# drop the camera or the LiDAR in phase 1 as in phase 2 (p = 1/3 each; not in an encoder stage; false: the paper's)
phase1_modality_drop: false
# phase 2's target: availability (the paper) or loss (per routed task the expert best for the frozen LLM; not in the paper)
route_target: availability
# optimizer.lr_scale: learning-rate factors per trainable group (phase 1: llm, bridge, planner, lidar_encoder,
# camera_encoder, slot_head, scene_slot_head, freespace_head, obstacle_head; phase 2: router), e.g. `{llm: 3.0}`; null: one rate
# for all (not in the paper)
settings:
  phase1:
    max_epochs: ${trainer.max_epochs}
    optimizer: {lr: 3.0e-4, weight_decay: 0.01, warmup_steps: 20, lr_scale: null}
    loss_weights: {text: 1.0, waypoint: 1.0}
  phase2:
    max_epochs: 3
    optimizer: {lr: 1.0e-3, weight_decay: 0.0, warmup_steps: 5, lr_scale: null}
    loss_weights: {}
