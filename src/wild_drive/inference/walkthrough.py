"""What MoRo-Former does with one sample, as plain arrays to print or draw (``notebooks/02_model_walkthrough``).

    scene = model.encode(batch)
    view = bridge_view(model.bridge, scene, index=0)
    view.route_shares["obstacle"]   # [LiDAR, camera, fusion] shares of the task's queries, summing to 1
    view.lidar_windows.shape        # (Q_loc, H_l, W_l): each located query's eq.-2 window on the BEV grid

:func:`prompt_text` is the LLM's chat prompt with the bridge tokens' span shown as a count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

EXPERT_NAMES = ("LiDAR", "camera", "fusion")


@dataclass
class BridgeView:
    tasks: tuple[str, ...]  # the bridge's tasks, in query order
    routed_tasks: tuple[str, ...]  # the tasks whose queries the router assigns (the others have a fixed expert)
    located_task: list[str]  # (Q_loc,) the task of each query that has a reference point
    reference_points: np.ndarray  # (Q_loc, 3) vehicle frame, metres
    bev_centres: np.ndarray  # (Q_loc, 2) [row, col] on the BEV grid (pi_l of eq. 2)
    camera_pixels: np.ndarray  # (Q_loc, 2) [u, v] pixels (pi_c of eq. 2, in pixels)
    camera_visible: np.ndarray  # (Q_loc,) bool, False behind the camera
    lidar_windows: np.ndarray  # (Q_loc, H_l, W_l) bool: the BEV tokens each query may attend (eq. 2)
    camera_windows: np.ndarray  # (Q_loc, H_c, W_c) bool: the camera tokens
    bev_extent: tuple[float, float, float, float] | None  # x_min, x_max, y_min, y_max of the BEV grid, metres
    camera_stride: float  # pixels per camera cell
    route_probs: np.ndarray  # (Q_r, 3) router probabilities [LiDAR, camera, fusion] (unavailable experts at 0)
    routed_task: list[str]  # (Q_r,) the task of each routed query
    route_shares: dict[str, list[float]]  # per task: the share of its queries each expert decodes (sums to 1)
    available: np.ndarray  # (3,) bool: which experts had their input


def bridge_view(bridge, scene, index: int = 0) -> BridgeView:
    """Reference points, eq.-2 windows and routing of sample ``index`` of ``scene`` (a MoRo-Former bridge)."""
    if not hasattr(bridge, "route_and_decode"):
        raise ValueError(f"bridge_view reads a MoRo-Former's routing; {type(bridge).__name__} has none")
    with torch.no_grad():
        bev, camera_grid, visible = bridge.project_references(scene)  # (B, Q_loc, 2) x2, (B, Q_loc)
        windows = bridge.local_windows(scene)[index]  # (Q_loc, N_l + N_c)
        routed = bridge.route_and_decode(scene)
    n_l = scene.num_lidar
    lidar = windows[:, :n_l].reshape(-1, *scene.lidar_grid) if n_l else windows.new_zeros(windows.shape[0], 0, 0)
    camera = windows[:, n_l:].reshape(-1, *scene.camera_grid)
    available = routed.available[index]  # (3,)
    logits = (
        routed.route_logits[index].float().masked_fill(~available, float("-inf"))
    )  # (Q_r, 3), as the router chooses
    task_of_query = bridge.task_of_query.tolist()
    # (3, Q) each query's branches under hard routing (a task in every branch counts in each of its present ones)
    member = (bridge.membership(routed.assignment) & routed.available[:, :, None])[index].float()
    per_query = member / member.sum(0, keepdim=True).clamp(min=1.0)
    shares = {task: per_query[:, bridge.task_of_query == t].mean(1).tolist() for t, task in enumerate(bridge.tasks)}
    extent = None
    if scene.point_cloud_range is not None:
        x_min, y_min = float(scene.point_cloud_range[0]), float(scene.point_cloud_range[1])
        rows, cols = scene.lidar_grid
        extent = (x_min, x_min + cols * scene.bev_cell, y_min, y_min + rows * scene.bev_cell)
    pixels = (camera_grid[index] + 0.5) * scene.camera_stride  # [row, col] cells -> [v, u] pixels
    return BridgeView(
        tasks=tuple(bridge.tasks),
        routed_tasks=tuple(bridge.routed_tasks),
        located_task=[bridge.tasks[task_of_query[q]] for q in bridge.located_query_index.tolist()],
        reference_points=bridge.reference_points.cpu().numpy(),
        bev_centres=bev[index].cpu().numpy(),
        camera_pixels=pixels.flip(-1).cpu().numpy(),
        camera_visible=visible[index].cpu().numpy(),
        lidar_windows=lidar.cpu().numpy(),
        camera_windows=camera.cpu().numpy(),
        bev_extent=extent,
        camera_stride=float(scene.camera_stride),
        route_probs=logits.softmax(-1).nan_to_num(0.0).cpu().numpy(),
        routed_task=[bridge.tasks[task_of_query[q]] for q in bridge.routed_query_index.tolist()],
        route_shares=shares,
        available=available.cpu().numpy(),
    )


def prompt_text(llm, num_tokens: int) -> str:
    """The LLM's chat prompt as text, the bridge's ``num_tokens`` tokens shown as one ``<N bridge tokens>`` mark where
    they are spliced in; the answer follows the prompt's last line."""
    decode = lambda ids: llm.tokenizer.decode(ids, skip_special_tokens=False)  # noqa: E731
    return f"{decode(llm.prompt_before)}<{num_tokens} bridge tokens>{decode(llm.prompt_after)}"


__all__ = ["BridgeView", "EXPERT_NAMES", "bridge_view", "prompt_text"]
