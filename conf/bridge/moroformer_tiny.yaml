# CPU-size MoRo-Former as the paper builds it: 5 tasks x 6 queries, width 64, two decoder layers per expert; eq. 2's
# windows in the router only, experts over every valid token, each task's branch pooled to 2 tokens
# (5 x 3 x 2 = 30 LLM tokens, as many as qformer_tiny's). Where the paper is silent: docs/architecture.md.
name: moroformer
dim: 64
heads: 4
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 6
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: null             # the routed tasks' queries have reference points
fixed_expert: all               # the tasks not routed keep every expert's branch (stacked, as in phase 1)
expert_layers: 2
router_layers: 1
compressed_tokens: 2            # per task and branch (eq. 5)
compression: attention
window_lidar: 9                 # l_l, BEV cells (2 m each with voxelnet_small.yaml): 18 m windows
window_camera: 7                # l_c, camera cells (16 px each)
reference_x: [-16.0, 16.0]
reference_y: [6.0, 12.0]        # 2 rows x 3 columns over the near field (3-12 m ahead; the camera sees the ground from 5.5 m)
reference_z: -1.7
reference_half_angle: 20.0      # inside the camera's view (about +-23 degrees)
routing: all
expert_windows: false
self_attention: all
query_identity: false
