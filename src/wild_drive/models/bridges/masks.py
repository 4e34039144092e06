"""Pure geometry of MoRo-Former's locality (paper eq. 2): reference points and the local window mask."""

from __future__ import annotations

import math

import torch


def reference_grid(
    num: int, *, x_range=(-10.0, 10.0), y_range=(6.0, 36.0), z: float = -1.7, half_angle_deg: float = 20.0
) -> torch.Tensor:
    """``(num, 3)`` vehicle-frame points on a near-square grid in front of the vehicle.

    Rows run forward (Y, ``y_range``), columns across (X): the columns of a row at distance y span
    ``+-y tan(half_angle_deg)`` (clipped to ``x_range``), a fan inside a forward camera's view (ORFD's camera
    sees about +-23 degrees), so every point has a camera window as well as a BEV one. ``z`` defaults to the ground under ORAD-3D's
    vehicle origin (the LiDAR, about 1.7 m above the road). A rows x cols >= num grid is filled row by row.
    """
    if num <= 0:
        raise ValueError(f"reference_grid: num must be positive, got {num}")
    rows = max(1, int(math.floor(math.sqrt(num))))
    cols = int(math.ceil(num / rows))
    ys = torch.linspace(float(y_range[0]), float(y_range[1]), rows) if rows > 1 else torch.tensor([sum(y_range) / 2])
    unit = torch.linspace(-1.0, 1.0, cols) if cols > 1 else torch.zeros(1)
    spread = ys * math.tan(math.radians(half_angle_deg))  # (rows,)
    xx = (unit[None] * spread[:, None]).clamp(float(x_range[0]), float(x_range[1]))
    yy = ys[:, None].expand(rows, cols)
    points = torch.stack((xx, yy, torch.full_like(xx, float(z))), dim=-1).reshape(-1, 3)
    return points[:num]


def window_mask(centres: torch.Tensor, coords: torch.Tensor, window: float) -> torch.Tensor:
    """``centres (B, Q, 2)``, token ``coords (N, 2)`` -> ``(B, Q, N)``: ``||coords - centre||_inf <= window / 2``.

    NaN centres (a projection that does not exist) select nothing.
    """
    distance = (coords[None, None] - centres[:, :, None]).abs().amax(-1)  # (B, Q, N)
    return distance <= window / 2.0


def local_mask(
    *,
    bev_centres: torch.Tensor,
    lidar_coords: torch.Tensor,
    window_lidar: float,
    camera_centres: torch.Tensor,
    camera_visible: torch.Tensor,
    camera_coords: torch.Tensor,
    window_camera: float,
) -> torch.Tensor:
    """Eq. 2 over the fused sequence ``[F'_l ; F'_c]``: ``(B, Q, N_l + N_c)`` bool.

    ``bev_centres`` / ``camera_centres`` are pi_l(r_i) / pi_c(r_i) in grid units, ``*_coords`` are
    phi_l / phi_c; ``camera_visible (B, Q)`` is False for reference points behind the camera.
    """
    lidar = window_mask(bev_centres, lidar_coords, window_lidar)  # (B, Q, N_l)
    camera = window_mask(camera_centres, camera_coords, window_camera) & camera_visible[..., None]  # (B, Q, N_c)
    return torch.cat((lidar, camera), dim=-1)
