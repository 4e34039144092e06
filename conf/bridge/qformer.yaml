# BLIP-2-style Q-Former with the same number of queries as MoRo-Former (5 x 64 = 320; Table III ablation).
name: qformer
dim: 256
heads: 8
num_queries: 320
layers: 4
