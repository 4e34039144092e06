name: straight_line
hidden_dim: 64
