defaults:
  - two_phase
  - _self_
phases: [1]
