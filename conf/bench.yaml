# Runtime benchmark on random weights: `python -m wild_drive.bench sizes=[tiny,0_5b]` (wild_drive.inference.bench).
defaults:
  - paths: default
  - hydra: default
  - optional local: default
  - _self_

task_name: bench
sizes: [tiny, 0_5b]          # tiny | 0_5b | 3b (the experiments' components)
prompt_layouts: null         # null: the experiment's llm.prompt_layout; [paper, text_first]: each, same weights
variants: [hf_generate, greedy, structured, speculative_hit, speculative_miss]
pipeline_variants: [hf_generate, structured]
quantize: [none, int8]       # int8 on the CPU; nf4 on CUDA
dtypes: [fp32, bf16]         # bf16: autocast (the unquantised model only)
batch_sizes: [1, 8, 32]      # throughput rows: structured decoding, LLM stage
repeats: 2
budget_s: 900                # per size: what would start after it is listed as skipped
gemm_size: 2048              # the bound: n x n x n products timed at the start of the run, per dtype
gemm_seconds: 1.0            # per dtype: the best call of those it takes
threads: null
device: null                 # null: cuda where there is one, else cpu
cache_dir: ${paths.cache_dir}
output_file: ${hydra:runtime.output_dir}/bench.jsonl
