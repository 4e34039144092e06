# Auxiliary slot classifier on the tokens the LLM reads (wild_drive.models.heads): one learned query
# per caption slot pools the bridge tokens, a linear layer per slot predicts its canonical value.
# Its loss is `slots` in phase.settings.phase1.loss_weights. Not part of the paper's Wild-Drive.
name: attention_pool
vocab: null          # null: the closed vocabularies of conf/benchmark/orc2p.yaml
task_aligned: false  # true: each slot pools only its own task's tokens (MoRo-Former's token_task)
positions: false     # true: add an embedding of each token's grid cell (for the encoder tokens, scene_slot_head)
