"""Where the labelled obstacle stands, from a frame's ``labels/<ts>.json`` (a pure function).

The synthetic world writes, beside the caption slots, the chosen obstacle's ``obstacle_range_m`` (to its
footprint) and ``obstacle_bearing_deg`` (of its centre, positive to the left; ``wild_drive.synth.labels``).
In the vehicle frame (X right, Y forward) that is ``x = -r sin(b)``, ``y = r cos(b)``. A dense target for
heads that localise the obstacle (``obstacle_head``); real ORAD-3D frames have no ``labels/`` file, so no
target. Not in the paper.

It also lists every obstacle ahead with its role under the labelling rule (``obstacles_ahead``: ``corridor``,
``beside``, ``off``), which :func:`obstacle_roles` turns into rows ``x, y, role code``: a target for each obstacle
in view, not only the chosen one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

NO_OBSTACLE = (math.nan, math.nan)
# role codes of ``obstacle_roles`` (0: no obstacle, the empty BEV cell of ``obstacle_targets.role_targets``)
ROLE_CODES = {"corridor": 1, "beside": 2, "off": 3}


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
        raise ValueError(
            f"{path}: obstacle_range_m {rng!r} needs a numeric obstacle_bearing_deg, got {bearing!r}"
        ) from None
    if not (math.isfinite(r) and math.isfinite(b)) or r < 0:
        raise ValueError(f"{path}: obstacle_range_m {rng!r} / obstacle_bearing_deg {bearing!r} is not a location")
    return -r * math.sin(b), r * math.cos(b)


def obstacle_roles(labels: Mapping | None, path: str | Path = "labels") -> np.ndarray | None:
    """``(K, 3)`` float32 rows ``x, y, role code`` (:data:`ROLE_CODES`) of the obstacles ahead; None when the labels
    do not list them (no file, or no ``obstacles_ahead`` key). ``path`` names the file in errors."""
    if labels is None or "obstacles_ahead" not in labels:
        return None
    rows = []
    for i, entry in enumerate(labels["obstacles_ahead"]):
        try:
            x, y, role = float(entry["x"]), float(entry["y"]), ROLE_CODES[entry["role"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"{path}: obstacles_ahead[{i}] = {entry!r} is not {{x, y, role in {sorted(ROLE_CODES)}}} ({exc!r})"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{path}: obstacles_ahead[{i}] has no finite x, y: {entry!r}")
        rows.append((x, y, role))
    return np.array(rows, dtype=np.float32).reshape(-1, 3)
