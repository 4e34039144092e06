"""Wild-Drive: camera + LiDAR encoders, the MoRo-Former bridge, a small LLM that writes structured
off-road scene captions, and a planning token decoded into future trajectories (OR-C2P benchmark).

Importing the package is cheap: heavy dependencies (torch, transformers, ...) load only in the
modules that use them.
"""

__version__ = "0.1.0"
