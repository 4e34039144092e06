# CoverNet: classification over a fixed trajectory set (K, T, 2) built from the training futures
# (wild_drive.models.planners.trajectory_set.epsilon_cover) and saved with the benchmark.
name: covernet
trajectory_set: ${data.manifest_dir}/trajectory_set.npy
horizons: [1.0, 2.0, 5.0, 10.0]
hidden_dim: 256
dropout: 0.0
