"""The learning-rate factor of a training step: linear warm-up, then cosine to 10 %, once or in two segments."""

from __future__ import annotations

import math


def lr_factor(step: int, total: int, warmup: int, restart_at: int = 0) -> float:
    """Factor of the base learning rate at optimiser ``step`` of ``total``: ``warmup`` steps rising linearly, then a
    cosine from 1 to 0.1. With ``0 < restart_at < total`` the steps from ``restart_at`` on run the same schedule
    again over what is left (the encoder warm-up's steps are one segment, the rest of phase 1 the other), each
    segment's warm-up at most a tenth of it."""
    start, length = 0, total
    if 0 < restart_at < total:
        start, length = (0, restart_at) if step < restart_at else (restart_at, total - restart_at)
    local = step - start
    rise = min(warmup, max(length // 10, 1))
    if local < rise:
        return (local + 1) / rise
    progress = min((local - rise) / max(length - rise, 1), 1.0)
    return 0.1 + 0.45 * (1 + math.cos(math.pi * progress))
