# MoRo-Former, paper section III-B: 5 tasks x 64 queries, three experts, routing on three tasks.
name: moroformer
dim: 256
heads: 8
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 64
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: null              # tasks whose queries have reference points (null: the routed ones; not in the paper)
query_positions: false          # true: located queries add the positional code of pi_l(r_i), pi_c(r_i) (not in the paper)
proposal_tasks: []              # located tasks whose reference points are the obstacle head's best BEV cells (not in the paper)
fixed_expert: fusion            # expert of the tasks that are not routed (or a task -> expert mapping)
expert_layers: 2
router_layers: 1
compressed_tokens: 8            # per task and branch: 5 x 3 x 8 = 120 LLM tokens in both routing modes
compression: attention          # attention: learned seeds pool each branch's queries; ordered: flattened in query order;
                                # none: every query a token (compressed_tokens = queries_per_task) (both not in the paper)
group_embedding: true           # eq. 1's E_g per task (false: not in the paper)
projector: mlp                  # eq. 5's MLP to d_llm; linear: one linear layer (not in the paper)
window_lidar: 5                 # l_l, BEV cells (1.28 m each with voxelnet.yaml)
window_camera: 5                # l_c, camera cells (16 px each)
reference_x: [-10.0, 10.0]      # fixed 8 x 8 reference grid in front of the vehicle, metres
reference_y: [6.0, 36.0]
reference_z: -1.7
reference_half_angle: 20.0      # fan of +-20 deg (inside the camera's view); null: rectangle
routing: all                    # phase 1; phase 2 / inference set bridge.routing = "hard"
mask_unavailable_experts: true
expert_windows: true            # located queries' expert cross-attention stays inside their eq.-2 windows (false: whole sequence)
query_identity: true            # a learned embedding per query, added where it attends in every layer (DETR; not in the paper)
