# The paper's planner: planning token s -> two MLP layers -> action latent z -> GRU over the horizons.
name: gru
horizons: [1.0, 2.0, 5.0, 10.0]
num_modes: 6
latent_dim: 256
hidden_dim: 256
classification_weight: 1.0
dropout: 0.0
