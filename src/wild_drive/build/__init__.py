"""The OR-C2P builder (``python -m wild_drive.build root=DIR out_dir=DIR``), paper section IV.

Modules: ``odometry`` (KISS-ICP poses, trajectory error), ``trajectory`` (B-spline path, waypoints,
velocity), ``actions`` (K-means action vocabulary), ``trajectory_set`` (CoverNet / MultiPath set),
``qa`` (templates: render / parse), ``sequence`` (one sequence), ``manifest`` (records),
``parts`` (one sequence's result on disk), ``workers`` (the passes in parallel, restartable),
``pipeline`` (``build_benchmark``), ``__main__`` (the Hydra app).
"""
