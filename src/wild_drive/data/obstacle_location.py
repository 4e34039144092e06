"""Where the labelled obstacle stands, from a frame's ``labels/<ts>.json`` (a pure function).

The synthetic world writes, beside the caption slots, the chosen obstacle's ``obstacle_range_m`` (to its
footprint) and ``obstacle_bearing_deg`` (of its centre, positive to the left; ``wild_drive.synth.labels``).
In the vehicle frame (X right, Y forward) that is ``x = -r sin(b)``, ``y = r cos(b)``. A dense target for
heads that localise the obstacle (``obstacle_head``); real ORAD-3D frames have no ``labels/`` file, so no
target. Not in the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

NO_OBSTACLE = (math.nan, math.nan)


def obstacle_location(labels: Mapping | None, path: str | Path = "labels") -> tuple[float, float] | None:
    """``(x, y)`` metres of the labelled obstacle; ``NO_OBSTACLE`` (NaN, NaN) when the labels say there is
    none; None when they do not say (no file, or no ``obstacle_range_m`` key). ``path`` names the file in errors."""
    if labels is None or "obstacle_range_m" not in labels:
        return None
    rng, bearing = labels["obstacle_range_m"], labels.get("obstacle_bearing_deg")
    if rng is None:
        return NO_OBSTACLE
    try:
        r, b = float(rng), math.radians(float(bearing))
    except (TypeError, ValueError):
        raise ValueError(f"{path}: obstacle_range_m {rng!r} needs a numeric obstacle_bearing_deg, got {bearing!r}") from None
    if not (math.isfinite(r) and math.isfinite(b)) or r < 0:
        raise ValueError(f"{path}: obstacle_range_m {rng!r} / obstacle_bearing_deg {bearing!r} is not a location")
    return -r * math.sin(b), r * math.cos(b)
