# CPU-size MoRo-Former: 5 tasks x 8 queries, width 64, 2 tokens per task and branch (30 LLM tokens).
name: moroformer
dim: 64
heads: 4
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 8
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: null              # tasks whose queries have reference points (null: the routed ones; not in the paper)
query_positions: false          # true: located queries add the positional code of pi_l(r_i), pi_c(r_i) (not in the paper)
fixed_expert: fusion
expert_layers: 1
router_layers: 1
compressed_tokens: 2
compression: attention          # attention: learned seeds pool each branch's queries; ordered: flattened in query order;
                                # none: every query a token (compressed_tokens = queries_per_task) (both not in the paper)
group_embedding: true           # eq. 1's E_g per task (false: not in the paper)
projector: mlp                  # eq. 5's MLP to d_llm; linear: one linear layer (not in the paper)
window_lidar: 5                 # BEV cells (2 m each with voxelnet_small.yaml)
window_camera: 5                # camera cells (16 px each)
reference_x: [-10.0, 10.0]
reference_y: [6.0, 36.0]
reference_z: -1.7
reference_half_angle: 20.0       # fan of +-20 deg (inside the camera's view); null: rectangle
routing: all
mask_unavailable_experts: true
expert_windows: false
