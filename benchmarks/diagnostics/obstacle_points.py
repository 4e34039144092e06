"""How many LiDAR returns the labelled obstacle gets, by the caption's distance bin (the synthetic world).

Re-renders every frame of ``--split`` of the world that ``--preset`` and ``--seed`` write (the same sequences,
from their seeds; nothing is read from disk) and counts the points of its scan that hit the obstacle its labels
answer (``obstacle_index``), per ``obstacle_distance`` bin: near < 10 m, mid 10-25 m, far 25-40 m.

    .venv/bin/python benchmarks/diagnostics/obstacle_points.py [--preset mini] [--seed 0] [--split testing]
"""

from __future__ import annotations

import argparse


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="mini")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", choices=("training", "validation", "testing"), default="testing")
    args = parser.parse_args()

    import numpy as np

    from wild_drive.synth import sequence_specs
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.world import build_sequence, render_frame

    cfg = load_config(args.preset)
    points: dict[str, list[int]] = {"near": [], "mid": [], "far": []}
    for spec in (s for s in sequence_specs(cfg, args.seed) if s.split == args.split):
        seq = build_sequence(spec, cfg.world)
        for tick in seq.frame_ticks:
            frame = render_frame(seq, int(tick), cfg.world)
            if frame.labels["obstacle_index"] is not None:
                hits = int((frame.lidar.obstacle == frame.labels["obstacle_index"]).sum())
                points[frame.labels["obstacle_distance"]].append(hits)
    print(f"{args.preset} world, seed {args.seed}, {args.split}: LiDAR returns on the labelled obstacle")
    for name, counts in points.items():
        if counts:
            q25, q50, q75 = np.percentile(counts, [25, 50, 75])
            print(
                f"  {name:4s}: {len(counts):4d} frames, median {q50:.0f} (quartiles {q25:.0f} / {q75:.0f}), "
                f"{sum(c == 0 for c in counts)} with none, {sum(c <= 5 for c in counts)} with 5 or fewer"
            )


if __name__ == "__main__":
    main()
