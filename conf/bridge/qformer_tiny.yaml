# CPU-size Q-Former with the same number of queries as moroformer_tiny (5 x 8 = 40).
name: qformer
dim: 64
heads: 4
num_queries: 40
layers: 2
cross_attention_freq: 1
