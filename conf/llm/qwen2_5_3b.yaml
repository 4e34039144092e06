# Qwen/Qwen2.5-3B-Instruct (Wild-Drive-3B). A Hugging Face snapshot folder, loaded offline (local_files_only);
# when weights_dir has no config.json the local HF cache is tried, then MissingWeightsError.
name: qwen2_5_3b
weights_dir: ${paths.weights_dir}/Qwen2.5-3B-Instruct
# The Hugging Face hub cache tried when weights_dir has no snapshot (null: the default cache).
hf_cache_dir: null
# pretrained | random (same architecture, random weights: latency benchmarks only).
init: pretrained
# auto keeps the checkpoint's dtype (bfloat16); float32 on CPUs without bf16 support.
dtype: auto
# 4-bit NF4 through bitsandbytes (CUDA only).
load_in_4bit: false
# Paper section V-B: LoRA with rank and alpha 16.
lora:
  r: 16
  alpha: 16
  dropout: 0.05
  target_modules: [q_proj, k_proj, v_proj, o_proj, gate_proj, up_proj, down_proj]
cache_dir: ${paths.cache_dir}
seed: null
questions: null
system_prompt: null
instruction: null
padding_side: right
gradient_checkpointing: false
# matmul dtype of the LM head in the text loss (models/llm/head_loss.py): auto = bf16 where the hardware
# has it (CUDA, CPUs with AVX512-BF16 / AMX), else float32; float32 = exact F.cross_entropy.
head_dtype: auto
# answer tokens whose loss is below this get no gradient (their part of the head's second pass is skipped;
# models/llm/head_loss.py); 0: every token's exact gradient
head_skip_below: 0.0
# a masked bridge token (a hard-routed MoRo-Former branch left empty) keeps its slot's position: slots | attended
bridge_positions: slots
# where the bridge tokens sit in the user turn: paper = between the instruction and the questions (the paper's order);
# text_first = after all the prompt's text, which is then one fixed prefix whose KV cache decoding computes once
prompt_layout: paper
