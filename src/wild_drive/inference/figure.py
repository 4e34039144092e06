"""The figure of one prediction, in the style of the paper's qualitative figure.

Left: the camera image with the predicted trajectory projected (red; the other modes thin and faint) and the ground
truth (green) where known. Middle: a bird's-eye view of the LiDAR points (coloured by height) with the labelled
obstacles and the same trajectories. Right: the caption's slots (the truth beside a wrong one), the routing per task
and the stage timings. In both views the truth is drawn first and widest and the chosen mode last, narrower, so where
they agree the red line runs inside a green band instead of vanishing under it (:func:`draw_paths`).
:func:`write_gif` strings a sequence's figures together.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_GROUND_Z = -1.7  # vehicle-frame ground height where the points do not say (ORAD-3D's LiDAR above the ground)
BEV_RANGE = (-20.0, 20.0, -5.0, 45.0)  # x min / max, y min / max, metres
# line widths (points) per view: the truth wider than the chosen mode, so both show where they agree
CAMERA_WIDTHS = {"truth": 6.0, "chosen": 2.5, "other": 1.0}
BEV_WIDTHS = {"truth": 5.0, "chosen": 2.0, "other": 0.8}


def ground_height(points: np.ndarray) -> float:
    """The ground's z below the path ahead: a low percentile of the points in a corridor in front of the vehicle."""
    if len(points):
        ahead = points[(np.abs(points[:, 0]) < 4) & (points[:, 1] > 2) & (points[:, 1] < 15)]
        if len(ahead) >= 20:
            return float(np.percentile(ahead[:, 2], 10))
    return DEFAULT_GROUND_Z


def dense_path(waypoints: np.ndarray, per_segment: int = 12) -> np.ndarray:
    """(T, 2) waypoints -> (K, 2) a polyline from the vehicle (origin) through them, for drawing."""
    path = np.concatenate((np.zeros((1, 2)), np.asarray(waypoints, dtype=float)))
    t = np.linspace(0, 1, per_segment, endpoint=False)[:, None]
    pieces = [a + (b - a) * t for a, b in zip(path[:-1], path[1:])]
    return np.concatenate(pieces + [path[-1:]])


def project(path_xy: np.ndarray, ground_z: float, cam_K: np.ndarray, cam_RT: np.ndarray) -> np.ndarray:
    """(K, 2) ground-plane points -> (K, 2) pixels, NaN behind the camera."""
    xyz = np.concatenate((path_xy, np.full((len(path_xy), 1), ground_z)), axis=1)
    cam = xyz @ cam_RT[:3, :3].T + cam_RT[:3, 3]
    uvw = cam @ cam_K.T
    uv = uvw[:, :2] / np.maximum(cam[:, 2:3], 1e-6)
    uv[cam[:, 2] <= 0.1] = np.nan
    return uv


def draw_paths(ax, modes: list[np.ndarray], scores, truth: np.ndarray | None, widths: dict[str, float]) -> None:
    """Plot (K, 2) polylines on ``ax``: the truth (green) first, the other modes thin and faint from the lowest score
    up, the chosen mode (the highest score, red) last, on top of them all."""
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], color="lime", lw=widths["truth"], solid_capstyle="round")
    order = np.argsort(scores)  # lowest first: the chosen mode is drawn last
    for mode in order[:-1]:
        ax.plot(modes[mode][:, 0], modes[mode][:, 1], color="red", lw=widths["other"], alpha=0.35)
    chosen = modes[order[-1]]
    ax.plot(chosen[:, 0], chosen[:, 1], color="red", lw=widths["chosen"])


def draw(record: dict, sample: dict, path: str | Path) -> Path:
    """Write the figure of one prediction record (``predict``'s JSON line) and its input sample to ``path``."""
    fig = prediction_figure(record, sample)
    import matplotlib.pyplot as plt  # after prediction_figure chose the Agg backend

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight", facecolor="white")
    plt.close(fig)
    return path


def prediction_figure(record: dict, sample: dict):
    """The figure of one prediction record and its input sample (a matplotlib Figure: camera, BEV, caption axes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    image = sample["image"].permute(1, 2, 0).numpy()  # (H, W, 3)
    points = sample["points"].numpy()
    cam_K, cam_RT = sample["cam_K"].numpy(), sample["cam_RT"].numpy()
    trajs = np.asarray(record["trajs"])  # (M, T, 2)
    scores = record["mode_scores"]
    truth = (
        np.asarray(record["waypoints"])[np.asarray(record["waypoint_mask"], dtype=bool)] if record["known"] else None
    )
    truth_path = dense_path(truth) if truth is not None and len(truth) else None  # (K, 2) metres
    mode_paths = [dense_path(t) for t in trajs]
    ground = ground_height(points)

    fig = plt.figure(figsize=(16, 5.2), dpi=100)
    grid = fig.add_gridspec(1, 3, width_ratios=[1.7, 1.0, 1.25], wspace=0.08)
    ax = fig.add_subplot(grid[0])
    ax.imshow(image if record["camera_present"] else np.zeros_like(image))
    height, width = image.shape[:2]
    draw_paths(
        ax,
        [project(p, ground, cam_K, cam_RT) for p in mode_paths],
        scores,
        None if truth_path is None else project(truth_path, ground, cam_K, cam_RT),
        CAMERA_WIDTHS,
    )
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_axis_off()
    ax.set_title(
        f"{record['sequence']} {record['timestamp']}" + ("" if record["camera_present"] else " (no camera)"),
        fontsize=10,
    )

    bev = fig.add_subplot(grid[1])
    if len(points):
        keep = points[np.random.default_rng(0).permutation(len(points))[:30000]]
        bev.scatter(keep[:, 0], keep[:, 1], c=keep[:, 2], s=0.3, cmap="viridis", vmin=ground - 0.5, vmax=ground + 3)
    else:
        bev.text(0.5, 0.5, "no LiDAR", transform=bev.transAxes, ha="center", color="grey")
    roles = sample.get("obstacle_roles")
    if roles is not None and len(roles):
        roles = roles.numpy()
        roles = roles[roles[:, 2] != 0]
        bev.scatter(
            roles[:, 0],
            roles[:, 1],
            marker="s",
            s=60,
            facecolors="none",
            edgecolors="orange",
            lw=1.5,
            label="obstacles",
        )
    draw_paths(bev, mode_paths, scores, truth_path, BEV_WIDTHS)
    bev.plot([0], [0], marker="^", color="white", markeredgecolor="black", markersize=9)
    bev.set_xlim(*BEV_RANGE[:2])
    bev.set_ylim(*BEV_RANGE[2:])
    bev.set_aspect("equal")
    bev.set_facecolor("#202020")
    bev.set_title("BEV (red: predicted, green: truth)", fontsize=10)
    bev.tick_params(labelsize=7)

    text = fig.add_subplot(grid[2])
    text.set_axis_off()
    text.text(
        0, 1, caption_block(record), va="top", ha="left", family="monospace", fontsize=8.5, transform=text.transAxes
    )
    return fig


def caption_block(record: dict) -> str:
    from wild_drive.batch import SLOTS

    lines = ["caption (predicted" + (", truth where wrong)" if record["known"] else ")")]
    predicted = record.get("slots") or {}
    truth = record.get("labels") or {}
    for slot in SLOTS:
        value = predicted.get(slot) or "?"
        wrong = record["known"] and truth.get(slot) not in (None, value)
        lines.append(f"  {slot:<19}{value}" + (f"  ({truth[slot]})" if wrong else ""))
    sensors = [name for name, on in (("camera", record["camera_present"]), ("LiDAR", record["lidar_present"])) if on]
    lines += ["", f"sensors: {' + '.join(sensors) or 'none'}"]
    if record.get("routing"):
        lines.append("routing per task:")
        lines += [f"  {task:<11}{choice}" for task, choice in record["routing"].items()]
    lines += ["", f"mode scores: {' '.join(f'{s:.2f}' for s in sorted(record['mode_scores'], reverse=True)[:6])}"]
    timings = record.get("seconds") or {}
    if timings:
        lines.append(
            "seconds: "
            + ", ".join(f"{k.replace('_encoder', '')} {v:.3f}" for k, v in timings.items() if k != "total")
            + f"; total {timings.get('total', 0):.3f}"
        )
    return "\n".join(_wrap(line, 58) for line in lines)


def _wrap(line: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(line, width, subsequent_indent="    ")) if len(line) > width else line


def write_gif(frames: list[Path], path: str | Path, *, seconds_per_frame: float = 0.3) -> Path:
    """An animated GIF of ``frames`` (PNG paths) in order, each resized to the first's size."""
    from PIL import Image

    if not frames:
        raise ValueError("write_gif: no frames")
    images = [Image.open(f).convert("RGB") for f in frames]
    size = images[0].size
    images = [im if im.size == size else im.resize(size) for im in images]
    path = Path(path)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(seconds_per_frame * 1000), loop=0)
    return path


def routing_summary(record: dict[str, Any]) -> dict[str, str]:
    """Per routed task the expert most of its queries went to, with the query counts [LiDAR, camera, fusion]."""
    names = ("LiDAR", "camera", "fusion")
    counts = record.get("route_counts_by_task") or {}
    return {task: f"{names[int(np.argmax(c))]} {c}" for task, c in counts.items()}
