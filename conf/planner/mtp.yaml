# MTP with nuScenes' loss: best mode by end-point angle then distance; smooth-L1 + CE.
name: mtp
horizons: [1.0, 2.0, 5.0, 10.0]
num_modes: 3
hidden_dim: 256
angle_threshold_degrees: 5.0
regression_weight: 1.0
# random (nuScenes) or nearest (smallest angle) when no mode is within the threshold.
no_candidate: random
dropout: 0.0
