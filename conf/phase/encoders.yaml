# The encoder stage alone (not in the paper): phase 1's encoder warm-up, nothing else, saved once per seed so that every
# row of a comparison starts from the same encoders (`encoders_from=RUN/phase1/checkpoints/last.ckpt`).
defaults:
  - two_phase
  - _self_
phases: [1]
settings:
  phase1:
    max_epochs: ${phase.phase1_encoder_epochs}
