"""``gt_image/<ts>_fillcolor.png``: ORFD's / ORAD-3D's free-space ground truth (road / non-road / sky).

The colours are *(inferred)*: the public loaders of ORFD (derived from SNE-RoadSeg) call a pixel road when
its blue channel is above 200; here a road pixel is written white, a non-road one black and the sky grey
(blue 128), so :func:`road_mask` (blue > 200) reads both conventions.
"""

from __future__ import annotations

import numpy as np

ROAD_RGB = (255, 255, 255)
NON_ROAD_RGB = (0, 0, 0)
SKY_RGB = (128, 128, 128)
ROAD, NON_ROAD, SKY = 1, 0, 2  # classes of :func:`fillcolor`
ROAD_BLUE_MIN = 200


def fillcolor(classes: np.ndarray) -> np.ndarray:
    """``(H, W)`` classes (``NON_ROAD`` / ``ROAD`` / ``SKY``) -> ``(H, W, 3)`` uint8 fill-colour image."""
    palette = np.zeros((3, 3), dtype=np.uint8)
    palette[NON_ROAD], palette[ROAD], palette[SKY] = NON_ROAD_RGB, ROAD_RGB, SKY_RGB
    return palette[np.asarray(classes, dtype=np.int64)]


def road_mask(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 fill-colour image -> ``(H, W)`` bool, True where the ground is traversable."""
    rgb = np.asarray(rgb)
    return rgb[..., 2] > ROAD_BLUE_MIN
