# Small trainable CNN (stride 16) for the CPU default; ~256x144 input -> 9x16 tokens.
name: tiny_cnn
out_dim: ${model_dim}
widths: [16, 32, 64, 96]
