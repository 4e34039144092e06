# LLaVA-style projector ("no query" baseline): 2x2-pooled grid tokens -> Linear-GELU-Linear.
name: mlp
lidar_pool: 2
camera_pool: 2
