"""MoRo-Former as the paper builds it, and its departures as options: what each option changes, and what it does not."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from hydra import compose, initialize_config_dir

from _scenes import random_scene
from wild_drive.config import config_dir
from wild_drive.models.bridges.masks import reference_grid
from wild_drive.models.bridges.moroformer import (
    CAMERA_EXPERT,
    FUSION_EXPERT,
    LIDAR_EXPERT,
    MoRoFormer,
    switch_balance_loss,
)

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py

TASKS = ("weather", "drivable", "terrain", "obstacle", "suggestion")


def bridge(**overrides) -> MoRoFormer:
    torch.manual_seed(0)
    kwargs = dict(
        in_dim=16,
        d_llm=24,
        dim=32,
        heads=2,
        queries_per_task=4,
        expert_layers=1,
        compressed_tokens=2,
        window_lidar=3,
        window_camera=5,
        tasks=TASKS,
    )
    return MoRoFormer(**{**kwargs, **overrides}).eval()


def test_the_literal_experts_read_tokens_outside_every_window():
    """Eq. 4's experts attend to every valid token: a LiDAR token outside every routed query's window changes the routed
    queries' LiDAR-expert outputs, and leaves the router's logits (which read only the windows) unchanged."""
    literal = bridge()
    scene = random_scene(1, 16, lidar_grid=(12, 12))
    window = literal.router_mask(scene)[0, :, : scene.num_lidar]  # (Q_r, N_l)
    outside = (~window.any(0)).nonzero().squeeze(1)
    assert len(outside) > 0
    changed = scene.lidar_tokens.clone()
    changed[:, outside] += 5.0 * torch.randn(1, len(outside), scene.lidar_tokens.shape[-1])
    with torch.no_grad():
        before, after = literal.route_and_decode(scene), literal.route_and_decode(replace(scene, lidar_tokens=changed))
    routed = literal.routed_query_index
    assert not torch.allclose(
        before.expert_outputs[:, LIDAR_EXPERT, routed], after.expert_outputs[:, LIDAR_EXPERT, routed]
    )
    torch.testing.assert_close(before.route_logits, after.route_logits)


@pytest.mark.parametrize("self_attention, crosses", [("all", True), ("task", False)])
def test_self_attention_between_tasks_follows_the_option(self_attention, crosses):
    """With ``all`` (the paper) a change to the weather's queries reaches the terrain's outputs through self-attention;
    with ``task`` it cannot (cross-attention alone never mixes queries)."""
    model = bridge(self_attention=self_attention)
    scene = random_scene(1, 16)
    with torch.no_grad():
        before = model.route_and_decode(scene).expert_outputs
        model.queries[: model.queries_per_task] += torch.randn(model.queries_per_task, 32)  # the weather's queries
        after = model.route_and_decode(scene).expert_outputs
    terrain = slice(2 * model.queries_per_task, 3 * model.queries_per_task)
    assert (not torch.allclose(before[:, :, terrain], after[:, :, terrain], atol=1e-6)) == crosses


def test_query_identity_is_off_by_default_and_a_parameter_when_on():
    assert bridge().query_pos is None
    on = bridge(query_identity=True)
    assert on.query_pos is not None and on.query_pos.shape == (on.num_queries, 32)


@pytest.mark.parametrize("camera_present", [True, False])
def test_tasks_not_routed_keep_every_present_branch_under_hard_routing(camera_present):
    """``fixed_expert: all``: the weather and drivable area keep their LiDAR, camera and fusion branches (those whose
    input is present) when the routed tasks keep one; their tokens equal the stacked layout's."""
    model = bridge(fixed_expert="all")
    scene = random_scene(2, 16, camera_present=torch.tensor([camera_present] * 2))
    with torch.no_grad():
        model.routing = "all"
        stacked = model(scene)
        model.routing = "hard"
        routed = model.route_and_decode(scene)
        hard = model.output(routed)
    per_task = 3 * model.compressed_tokens
    fixed_tokens = slice(0, 2 * per_task)  # weather, drivable: tokens [S^l; S^c; S^lc] each
    present = torch.tensor([True, camera_present, True]).repeat_interleave(model.compressed_tokens).repeat(2)
    assert torch.equal(hard.mask[:, fixed_tokens], present.expand(2, -1))
    torch.testing.assert_close(hard.tokens[:, fixed_tokens], stacked.tokens[:, fixed_tokens])
    routed_branches = routed.branch_mask[:, :, model.routed_query_index].sum(1)  # (B, Q_r)
    assert (routed_branches == 1).all(), "a routed query sits in exactly one branch"


def test_a_fixed_single_expert_still_puts_the_tasks_not_routed_in_that_branch_only():
    model = bridge(fixed_expert="camera")
    model.routing = "hard"
    with torch.no_grad():
        routed = model.route_and_decode(random_scene(2, 16))
    fixed = (model.fixed_assignment >= 0).nonzero().squeeze(1)
    assert len(fixed) == 2 * model.queries_per_task
    assert routed.branch_mask[:, CAMERA_EXPERT, fixed].all() and not routed.branch_mask[:, LIDAR_EXPERT, fixed].any()


def test_with_expert_forces_the_routed_queries_and_keeps_the_stacked_tasks():
    model = bridge(fixed_expert="all")
    model.routing = "hard"
    with torch.no_grad():
        routed = model.route_and_decode(random_scene(2, 16))
        forced = model.with_expert(routed, LIDAR_EXPERT)
        model.routing = "all"
        stacked = model(random_scene(2, 16))
    per_task = 3 * model.compressed_tokens
    terrain = forced.mask[:, 2 * per_task : 3 * per_task].view(2, 3, -1)  # (B, branch, S)
    assert (
        terrain[:, LIDAR_EXPERT].all() and not terrain[:, CAMERA_EXPERT].any() and not terrain[:, FUSION_EXPERT].any()
    )
    assert forced.mask[:, : 2 * per_task].all() and stacked.mask.all()


def test_switch_balance_loss_against_its_definition():
    """``E * sum_e f_e P_e``: 1 for uniform probabilities (whatever the assignment), E for every query on one expert
    with probability -> 1, and a hand-computed value in between."""
    uniform = torch.zeros(2, 5, 3)
    assignment = torch.randint(3, (2, 5))
    torch.testing.assert_close(switch_balance_loss(uniform, assignment), torch.tensor(1.0))
    certain = torch.tensor([0.0, 0.0, 50.0]).expand(2, 5, 3)
    torch.testing.assert_close(switch_balance_loss(certain, torch.full((2, 5), 2)), torch.tensor(3.0))
    logits = torch.log(torch.tensor([[[0.5, 0.25, 0.25], [0.2, 0.6, 0.2]]]))  # (1, 2, 3)
    f = torch.tensor([0.5, 0.5, 0.0])  # queries on experts 0 and 1
    p = torch.tensor([0.35, 0.425, 0.225])
    torch.testing.assert_close(switch_balance_loss(logits, torch.tensor([[0, 1]])), 3 * (f * p).sum())


def test_gumbel_routing_samples_in_training_reaches_the_router_and_is_argmax_in_evaluation():
    model = bridge(routing="gumbel")
    scene = random_scene(4, 16)
    with torch.no_grad():
        model.routing = "hard"
        hard = model.route_and_decode(scene)
        model.routing = "gumbel"
        evaluated = model.route_and_decode(scene)
    assert torch.equal(hard.assignment, evaluated.assignment)
    model.train()
    choices = torch.stack([model.route_and_decode(scene).assignment for _ in range(8)])  # (8, B, Q)
    assert (choices != choices[0]).any(), "training samples the experts"
    out = model(scene)
    (out.tokens.square().sum() + switch_balance_loss(out.route_logits, out.route_assignment)).backward()
    assert model.router_head[-1].weight.grad.abs().sum() > 0


def test_tiny_reference_points_lie_inside_the_image_and_over_the_near_field():
    """moroformer_tiny's fan projects inside the 256 x 144 image of the mini world's rig (ORFD's intrinsics scaled),
    on the ground 3-12 m ahead (the terrain labels' near field)."""
    from _scenes import calibration

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("train", overrides=["bridge=moroformer_tiny"]).bridge
    points = reference_grid(
        cfg.queries_per_task,
        x_range=cfg.reference_x,
        y_range=cfg.reference_y,
        z=cfg.reference_z,
        half_angle_deg=cfg.reference_half_angle,
    )  # (K, 3)
    assert ((points[:, 1] >= 3.0) & (points[:, 1] <= 12.0)).all()
    k, rt = calibration(1)
    camera = rt[0, :3, :3] @ points.T + rt[0, :3, 3:]  # (3, K) in the camera frame
    pixels = (k[0] @ camera)[:2] / camera[2]  # (2, K)
    assert (camera[2] > 0).all()
    assert ((pixels[0] > 0) & (pixels[0] < 256) & (pixels[1] > 0) & (pixels[1] < 144)).all(), pixels
    assert math.isclose(cfg.reference_half_angle, 20.0)
