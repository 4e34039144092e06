# CPU-size MoRo-Former: 5 tasks x 4 queries, width 64, every query a token (5 x 3 x 4 = 60 LLM tokens, 20 of them
# in a routed sample). No compression at this size (not in the paper, which pools 64 queries into 8 tokens): the
# seeds' pooling of 8 queries into 2 tokens dropped what the encoders carry (a fresh bridge on the frozen encoders of
# an obstacle-head run, `benchmarks/bridge_reading.py --eval-split testing --steps 600`: terrain 35.4 % with the
# pooling, 68.8 % with every one of 8 queries a token, 68.8 % with 4; docs/tiny-recipe.md, "Every query a token").
name: moroformer
dim: 64
heads: 4
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 4
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: null              # tasks whose queries have reference points (null: the routed ones; not in the paper)
query_positions: false          # true: located queries add the positional code of pi_l(r_i), pi_c(r_i) (not in the paper)
proposal_tasks: []              # located tasks whose reference points are the obstacle head's best BEV cells (not in the paper;
                                # [obstacle] with query_positions and expert_windows: the bridge tokens read the direction at
                                # 64.6 / 71.5 % instead of 50.7 / 52.1 %, the captions at 53.5 / 48.6 %; docs/tiny-recipe.md, "Obstacle queries")
fixed_expert: fusion
expert_layers: 1
router_layers: 1
compressed_tokens: 4
compression: none               # attention: learned seeds pool each branch's queries; ordered: flattened in query order;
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
