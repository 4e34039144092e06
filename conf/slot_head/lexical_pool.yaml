# The attention-pool slot head scored against the LLM's word embeddings of each value (wild_drive.models.heads.lexical):
# L_slots asks the bridge tokens to carry a slot's value as the caption's own word. Not in the paper, not the default
# (docs/experiments.md).
name: lexical_pool
vocab: null          # null: the closed vocabularies of conf/benchmark/orc2p.yaml
task_aligned: false  # true: each slot pools only its own task's tokens (MoRo-Former's token_task)
positions: false
scale: 10.0          # initial logit scale of the cosine (learned)
detach_words: false  # true: L_slots leaves the LLM's embeddings alone
