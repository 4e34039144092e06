"""Analytic vehicle motions for the builder's tests (independent of the code under test)."""

from __future__ import annotations

import numpy as np


def arc_poses(times_s: np.ndarray, speed: float, yaw_rate: float, yaw0: float = 0.0) -> np.ndarray:
    """Poses (N, 4, 4) of a vehicle driving at ``speed`` m/s with ``yaw_rate`` rad/s (left positive).

    The vehicle frame is X right, Y forward, Z up; at yaw 0 the vehicle looks along +Y of the world.
    """
    yaw = yaw0 + yaw_rate * times_s
    if abs(yaw_rate) < 1e-12:
        x = -np.sin(yaw0) * speed * times_s
        y = np.cos(yaw0) * speed * times_s
    else:
        radius = speed / yaw_rate
        x = radius * (np.cos(yaw) - np.cos(yaw0))
        y = radius * (np.sin(yaw) - np.sin(yaw0))
    poses = np.tile(np.eye(4), (len(times_s), 1, 1))
    c, s = np.cos(yaw), np.sin(yaw)
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c  # rotation about Z
    poses[:, 0, 3], poses[:, 1, 3] = x, y
    return poses


def arc_ego_offset(h: float, speed: float, yaw_rate: float) -> np.ndarray:
    """Where the vehicle is after ``h`` seconds, in its starting ego frame: [x right, y forward]."""
    if abs(yaw_rate) < 1e-12:
        return np.array([0.0, speed * h])
    radius = speed / yaw_rate
    phi = yaw_rate * h
    return np.array([-radius * (1 - np.cos(phi)), radius * np.sin(phi)])
