"""Pure metric functions: captions (slot accuracy, BLEU) and trajectories (FDE, minADE)."""
