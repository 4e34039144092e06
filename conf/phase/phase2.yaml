# Router only; start from phase 1's weights with `init_from=PATH/TO/phase1.ckpt`.
defaults:
  - two_phase
  - _self_
phases: [2]
