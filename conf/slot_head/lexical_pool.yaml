# The attention-pool slot head scored against the LLM's word embeddings of each value (wild_drive.models.heads.lexical):
# L_slots asks the bridge tokens to carry a slot's value as the caption's own word. Not in the paper, not the default:
# `python -m wild_drive.demo --data-dir data seed=1 slot_head=lexical_pool` (CPU with AMX): 59.6 % mean slot accuracy,
# FDE@10s 9.07 m, terrain 33.3, difficulty 42.4, direction 41.7, distance 60.4 % (attention_pool: 58.5 %, 9.48 m, 20.1 /
# 31.2 / 47.9 / 68.1 %); its own reading of the bridge tokens: terrain 55.6 % (benchmarks/diagnostics/head_reading.py). Seed 0:
# 62.5 % / 11.23 m (attention_pool: 65.6 % / 8.96 m), weather 87.5 (97.2), difficulty 45.1 % (61.8).
name: lexical_pool
vocab: null          # null: the closed vocabularies of conf/benchmark/orc2p.yaml
task_aligned: false  # true: each slot pools only its own task's tokens (MoRo-Former's token_task)
positions: false
scale: 10.0          # initial logit scale of the cosine (learned)
detach_words: false  # true: L_slots leaves the LLM's embeddings alone
