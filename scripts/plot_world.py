"""Picture of a synthetic world: camera frames beside a bird's-eye view of their LiDAR points.

    python scripts/plot_world.py --root DIR [--out docs/world.png] [--frames 6]
    python scripts/plot_world.py --preset tiny --out docs/world.png   # makes a world in a temp dir

Each row: the camera image with the LiDAR points projected (coloured by range), and the BEV of
the points in the vehicle frame (coloured by intensity), titled with the frame's labels.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path


def plot_world(root: Path, out: Path, n_frames: int = 6) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from wild_drive.data.orad3d import ORAD3D

    ds = ORAD3D(root)
    seqs = [s for split in ds.splits for s in ds.sequences(split)]
    # Spread the rows over sequences of different conditions.
    picks, seen = [], set()
    for seq in seqs:
        ts = seq.timestamps[len(seq.timestamps) // 2]
        cond = tuple(seq.frame(ts).labels()[k] for k in ("weather", "illumination"))
        if cond not in seen:
            seen.add(cond)
            picks.append(seq.frame(ts))
        if len(picks) == n_frames:
            break
    fig, axes = plt.subplots(len(picks), 3, figsize=(14, 2.9 * len(picks)), gridspec_kw={"width_ratios": [1.6, 1.6, 1]})
    axes = np.atleast_2d(axes)
    for row, frame in zip(axes, picks):
        image, pts, labels = frame.image(), frame.points(), frame.labels()
        uv, depth, valid = frame.project(pts[:, :3])
        row[0].imshow(image)
        row[0].set_title(f"{frame.sequence.name} {labels['weather']} / {labels['illumination']}", fontsize=8)
        row[1].imshow(image)
        row[1].scatter(uv[valid, 0], uv[valid, 1], c=np.minimum(depth[valid], 40), s=0.4, cmap="turbo")
        row[1].set_xlim(0, image.shape[1])
        row[1].set_ylim(image.shape[0], 0)
        row[1].set_title(
            f"terrain {labels['terrain']} ({labels['difficulty']}), {labels['availability']} -> {labels['free_space']}",
            fontsize=8,
        )
        near = (np.abs(pts[:, 0]) < 40) & (pts[:, 1] > -20) & (pts[:, 1] < 60)
        row[2].scatter(pts[near, 0], pts[near, 1], c=pts[near, 3], s=0.2, cmap="viridis", vmin=0, vmax=255)
        row[2].set_aspect("equal")
        row[2].set_xlim(-40, 40)
        row[2].set_ylim(-20, 60)
        row[2].set_title(
            f"BEV: {labels['obstacle']} {labels['obstacle_direction']} {labels['obstacle_distance']}", fontsize=8
        )
        for ax in row[:2]:
            ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, help="a written world (holding training/ ...)")
    parser.add_argument("--preset", default="tiny", help="make a world with this preset when --root is not given")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/world.png"))
    parser.add_argument("--frames", type=int, default=6)
    args = parser.parse_args()
    if args.root is None:
        from wild_drive.synth import make_world

        tmp = tempfile.mkdtemp(prefix="wild_drive_world_")
        args.root = make_world(
            tmp,
            preset=args.preset,
            seed=args.seed,
            splits={"training": 6, "validation": 0, "testing": 0},
            duration_s=1.0,
            image_width=320,
            image_height=180,
        )
    print(plot_world(args.root, args.out, args.frames))


if __name__ == "__main__":
    main()
