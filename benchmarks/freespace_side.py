"""What the free-space answer of a blocked track says, against where the blocker stands (the synthetic world's labels).

On a blocked track the world answers the free space ``left`` / ``right``: the side opposite the blocker's offset from
the track centre (``block_offset_m``: 0-0.4 m), or, for impassable terrain, the side the track bends to
(``wild_drive.synth.labels.drivable_labels``). This counts, over the blocked frames of a split, how often that side is
the one opposite the blocker as the vehicle sees it (the sign of the nearest corridor obstacle's vehicle-frame x in
``labels/<ts>.json``), the cue a camera or a LiDAR gives directly. Reads the labels only (nothing is rendered).

    .venv/bin/python benchmarks/freespace_side.py --data-dir data/synth-mini [--split testing]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path


def blocked_side(labels: dict) -> str:
    """How a blocked frame's free-space side relates to its nearest corridor obstacle's side in the vehicle frame."""
    corridor = [o for o in labels.get("obstacles_ahead", []) if o["role"] == "corridor"]
    if not corridor:
        return "no corridor obstacle (impassable terrain)"
    blocker = min(corridor, key=lambda o: o["range_m"])
    away = "left" if blocker["x"] > 0 else "right"  # x right positive: a blocker on the right leaves the left
    relation = "opposite the blocker" if labels["free_space"] == away else "on the blocker's side"
    return f"{relation}, |x| {'>' if abs(blocker['x']) > 0.5 else '<='} 0.5 m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="a synthetic world's root (holding training/ validation/ testing/)")
    parser.add_argument("--split", choices=("training", "validation", "testing"), default="testing")
    args = parser.parse_args()
    files = sorted(Path(args.data_dir, args.split).glob("*/labels/*.json"))
    if not files:
        raise SystemExit(f"no labels/*.json under {Path(args.data_dir, args.split)} (a synthetic world's split)")
    counts: Counter[str] = Counter()
    blocked = 0
    for path in files:
        labels = json.loads(path.read_text())
        if labels["availability"] == "blocked":
            blocked += 1
            counts[blocked_side(labels)] += 1
    print(f"{args.split}: {blocked} of {len(files)} frames blocked; their free-space side is")
    for key, n in sorted(counts.items()):
        print(f"  {key:50s} {n:5d}")


if __name__ == "__main__":
    main()
