# CPU-size MoRo-Former: 5 tasks x 6 queries, width 64, two decoder layers per expert, every query a token
# (5 x 3 x 6 = 90 LLM tokens stacked, 30 in a routed sample). The drivable area's queries are located too (fixed to the
# fusion expert), so every task but the weather reads the scene through its queries' eq.-2 windows.
name: moroformer
dim: 64
heads: 4
tasks: [weather, drivable, terrain, obstacle, suggestion]
queries_per_task: 6
routed_tasks: [terrain, obstacle, suggestion]
located_tasks: [drivable, terrain, obstacle, suggestion]
fixed_expert: fusion
expert_layers: 2
router_layers: 1
compressed_tokens: 6
compression: none               # every query a token (not in the paper, which pools 64 queries into 8 tokens)
window_lidar: 9                 # BEV cells (2 m each with voxelnet_small.yaml): 18 m windows
window_camera: 7                # camera cells (16 px each)
reference_x: [-16.0, 16.0]
reference_y: [9.0, 27.0]        # 2 rows x 3 columns: the windows cover 0-36 m ahead
reference_z: -1.7
reference_half_angle: 25.0
routing: all
query_identity: true            # a learned embedding per query, added where it attends in every layer (DETR)
