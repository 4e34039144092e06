# MoRo-Former, paper section III-B: 5 tasks x 64 queries, three experts, routing on three tasks; eq. 2's windows in
# the router only (where the paper is silent: docs/architecture.md).
name: moroformer
dim: 256
heads: 8
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 64
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: null             # tasks whose queries have reference points (null: the routed ones)
fixed_expert: all               # the tasks not routed keep every expert's branch (stacked, as in phase 1)
expert_layers: 2
router_layers: 1
compressed_tokens: 8            # per task and branch: 5 x 3 x 8 = 120 LLM tokens in both routing modes
compression: attention          # learned seeds pool each branch's queries (none: every query a token)
window_lidar: 5                 # l_l, BEV cells (1.6 m each with voxelnet.yaml)
window_camera: 5                # l_c, camera cells (16 px each)
reference_x: [-10.0, 10.0]      # fixed 8 x 8 reference grid in front of the vehicle, metres
reference_y: [6.0, 36.0]
reference_z: -1.7
reference_half_angle: 20.0      # fan of +-20 deg (inside the camera's view)
routing: all                    # phase 1; phase 2 / inference set bridge.routing = "hard"
expert_windows: false           # true: the experts' cross-attention inside eq. 2's windows too (not in the paper)
self_attention: all             # task: queries attend within their task only (not in the paper)
query_identity: false           # true: a learned embedding per query where it attends (DETR; not in the paper)
