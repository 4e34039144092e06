# CPU-size Q-Former with the same number of queries as moroformer_tiny (5 x 6 = 30), one token each.
name: qformer
dim: 64
heads: 4
num_queries: 30
layers: 2
