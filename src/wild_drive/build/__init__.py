"""The OR-C2P builder (``python -m wild_drive.build root=DIR out_dir=DIR``), paper section IV.

Modules: ``odometry`` (KISS-ICP poses, trajectory error), ``trajectory`` (B-spline path, waypoints,
velocity), ``actions`` (K-means action vocabulary), ``trajectory_set`` (CoverNet / MultiPath set),
``qa`` (templates: render / parse), ``sequence`` (one sequence), ``manifest`` (records),
``pipeline`` (``build_benchmark``), ``__main__`` (the Hydra app).
"""
