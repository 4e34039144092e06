"""Per-sample prediction records (what ``test`` and ``eval`` write) and the metrics computed from them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from wild_drive.batch import Batch


def prediction_records(
    batch: Batch, texts: list[str] | None, pred: dict[str, torch.Tensor], bridged: Any
) -> list[dict]:
    """One JSON-ready dict per sample: captions (predicted / reference), labels, trajectories, routing."""
    from wild_drive.build.qa import parse_caption

    trajs = pred["trajs"].float().cpu().numpy()  # (B, M, T, 2)
    logits = pred["logits"].float().cpu().numpy()  # (B, M)
    from wild_drive.batch import TASKS

    assignment = route_task = None
    if bridged is not None and getattr(bridged, "route_assignment", None) is not None:
        assignment = bridged.route_assignment.cpu().numpy()  # (B, Q_r)
        if getattr(bridged, "route_task", None) is not None:
            route_task = bridged.route_task.cpu().numpy()  # (Q_r,)
    records = []
    for i in range(batch.size):
        record = {
            "sequence": batch.sequence[i],
            "timestamp": int(batch.timestamp[i]),
            "weather": batch.weather[i],
            "illumination": batch.illumination[i],
            "camera_present": bool(batch.camera_present[i]),
            "lidar_present": bool(batch.lidar_present[i]),
            "labels": dict(batch.labels[i]),
            "caption": batch.caption[i],
            "trajs": trajs[i].tolist(),
            "mode_logits": logits[i].tolist(),
            "waypoints": batch.waypoints[i].cpu().tolist(),
            "waypoint_mask": batch.waypoint_mask[i].cpu().tolist(),
            "velocity": batch.velocity[i].cpu().tolist(),
        }
        if texts is not None:
            record["predicted_caption"] = texts[i]
            record["predicted_labels"] = parse_caption(texts[i], strict=False)  # None where unreadable
        if assignment is not None:
            record["route_counts"] = np.bincount(assignment[i], minlength=3).tolist()  # [LiDAR, camera, fusion]
            if route_task is not None:  # the same per routed task
                record["route_counts_by_task"] = {
                    TASKS[t]: np.bincount(assignment[i][route_task == t], minlength=3).tolist()
                    for t in sorted(set(route_task.tolist()))
                }
        records.append(record)
    return records


def trajectory_metrics(records: Sequence[dict], horizons: Sequence[float]) -> dict[str, float]:
    """ADE / FDE of mode 0 (highest score) at each horizon (``ade_10s``, ``fde_10s``, ``fde_10s_sq`` the squared form
    the paper writes) and FDE at the last valid one, minADE@5 / minFDE@5, hit and miss rate at 2 m: masked means over
    the records."""
    from wild_drive.metrics.trajectory import ade_at, aggregate, fde, fde_at, hit_rate, min_ade, min_fde, miss_rate

    trajs = torch.tensor([r["trajs"] for r in records])  # (N, M, T, 2)
    logits = torch.tensor([r["mode_logits"] for r in records])  # (N, M)
    target = torch.tensor([r["waypoints"] for r in records])  # (N, T, 2)
    mask = torch.tensor([r["waypoint_mask"] for r in records], dtype=torch.bool)  # (N, T)
    pred = {"trajs": trajs, "logits": logits}
    return {
        "fde_last": aggregate(fde(pred, target, mask)),
        "min_ade": aggregate(min_ade(pred, target, mask, k=5)),
        "min_fde": aggregate(min_fde(pred, target, mask, k=5)),
        "hit_rate_2m": aggregate(hit_rate(pred, target, mask, threshold=2.0)),
        "miss_rate_2m": aggregate(miss_rate(pred, target, mask, threshold=2.0)),
        **{f"fde_{h:g}s": aggregate(fde_at(pred, target, mask, horizon=h, horizons=horizons)) for h in horizons},
        **{
            f"fde_{h:g}s_sq": aggregate(fde_at(pred, target, mask, horizon=h, horizons=horizons, squared=True))
            for h in horizons
        },
        **{f"ade_{h:g}s": aggregate(ade_at(pred, target, mask, horizon=h, horizons=horizons)) for h in horizons},
    }


def constant_velocity_records(records: Sequence[dict], horizons: Sequence[float]) -> list[dict]:
    """The constant-velocity baseline: waypoints = v * t with v the ego velocity of the last second."""
    times = np.asarray(horizons)[:, None]  # (T, 1)
    out = []
    for r in records:
        traj = (np.asarray(r["velocity"])[None, :] * times)[None]  # (1, T, 2)
        out.append({**r, "trajs": traj.tolist(), "mode_logits": [0.0]})
    return out
