"""Behaviour of MoRo-Former's routing: hard aggregation, modality isolation, learning to avoid noise."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from _scenes import random_scene
from wild_drive.models.bridges.moroformer import (
    CAMERA_EXPERT,
    FUSION_EXPERT,
    LIDAR_EXPERT,
    MoRoFormer,
    expert_availability,
    route_targets,
)

TASKS3 = ("terrain", "obstacle", "suggestion")


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def tiny_bridge(**overrides) -> MoRoFormer:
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
    )
    kwargs.update(overrides)
    return MoRoFormer(**kwargs)


def test_hard_routing_keeps_only_the_assigned_expert_output():
    torch.manual_seed(0)
    bridge = tiny_bridge(routing="hard").eval()
    routed = bridge.route_and_decode(random_scene(3, 16))
    chosen = routed.expert_outputs.gather(1, routed.assignment[:, None, :, None].expand(-1, 1, -1, 32)).squeeze(1)
    assert torch.equal(routed.aggregated, chosen)
    # each query appears in exactly one branch: its expert's
    assert torch.equal(routed.branch_mask.sum(1), torch.ones_like(routed.assignment))
    assert torch.equal(routed.branch_mask.float().argmax(1), routed.assignment)
    for expert in range(3):
        inside = routed.branch_mask[:, expert]
        assert torch.equal(routed.branch_inputs[:, expert][inside], routed.expert_outputs[:, expert][inside])
    # the routed queries' assignment is the router's argmax; the others use their fixed expert
    routed_index = bridge.routed_query_index
    assert torch.equal(routed.assignment[:, routed_index], routed.route_logits.argmax(-1))
    fixed = torch.ones(bridge.num_queries, dtype=torch.bool)
    fixed[routed_index] = False
    assert (routed.assignment[:, fixed] == FUSION_EXPERT).all()


def test_straight_through_value_equals_hard_value_and_reaches_the_router():
    torch.manual_seed(0)
    bridge = tiny_bridge(routing="hard")
    scene = random_scene(2, 16)
    bridge.eval()
    with torch.no_grad():
        reference = bridge.route_and_decode(scene).aggregated
    bridge.train()  # no dropout in the tiny bridge, so train/eval differ only by the gate
    routed = bridge.route_and_decode(scene)
    torch.testing.assert_close(routed.aggregated, reference)
    routed.aggregated.square().sum().backward()
    assert bridge.router_head[-1].weight.grad is not None and bridge.router_head[-1].weight.grad.abs().sum() > 0


def test_output_token_count_is_the_same_in_both_modes():
    bridge = tiny_bridge()
    scene = random_scene(2, 16)
    lengths = {}
    for mode in ("all", "hard"):
        bridge.routing = mode
        out = bridge(scene)
        lengths[mode] = out.tokens.shape[1]
        assert out.mask.shape == out.tokens.shape[:2]
    assert lengths["all"] == lengths["hard"] == bridge.num_tokens == 5 * 3 * 2
    with pytest.raises(ValueError, match="routing"):
        bridge.routing = "soft"


def test_dropped_camera_changes_nothing_in_the_lidar_expert():
    torch.manual_seed(0)
    bridge = tiny_bridge(routing="hard").eval()
    scene = random_scene(2, 16)
    dropped = replace(
        scene,
        camera_tokens=torch.randn_like(scene.camera_tokens) * 10,
        camera_valid=torch.zeros_like(scene.camera_valid),
        camera_present=torch.zeros_like(scene.camera_present),
    )
    with torch.no_grad():
        full, drop = bridge.route_and_decode(scene), bridge.route_and_decode(dropped)
        out = bridge(dropped)
    assert torch.equal(full.expert_outputs[:, LIDAR_EXPERT], drop.expert_outputs[:, LIDAR_EXPERT])
    assert not torch.allclose(full.expert_outputs[:, CAMERA_EXPERT], drop.expert_outputs[:, CAMERA_EXPERT])
    # no query is sent to the absent camera, and no camera-branch token reaches the LLM
    assert (drop.assignment != CAMERA_EXPERT).all()
    tokens_per_branch = out.mask.view(2, 5, 3, 2)
    assert not tokens_per_branch[:, :, CAMERA_EXPERT].any()
    assert torch.isfinite(out.tokens).all()


def test_dropped_lidar_changes_nothing_in_the_camera_expert():
    torch.manual_seed(0)
    bridge = tiny_bridge(routing="all").eval()
    scene = random_scene(2, 16)
    dropped = replace(
        scene,
        lidar_valid=torch.zeros_like(scene.lidar_valid),
        lidar_present=torch.zeros_like(scene.lidar_present),
        lidar_tokens=torch.randn_like(scene.lidar_tokens),
    )
    with torch.no_grad():
        full, drop = bridge.route_and_decode(scene), bridge.route_and_decode(dropped)
        out = bridge(dropped)
    assert torch.equal(full.expert_outputs[:, CAMERA_EXPERT], drop.expert_outputs[:, CAMERA_EXPERT])
    assert not out.mask.view(2, 5, 3, 2)[:, :, LIDAR_EXPERT].any()
    assert out.mask.view(2, 5, 3, 2)[:, :, CAMERA_EXPERT].all()


def test_no_sensor_at_all_gives_finite_masked_output():
    bridge = tiny_bridge(routing="hard").eval()
    none = torch.zeros(2, dtype=torch.bool)
    out = bridge(random_scene(2, 16, lidar_present=none, camera_present=none))
    assert torch.isfinite(out.tokens).all() and not out.mask.any()


def test_route_targets_and_availability():
    lidar = torch.tensor([True, False, True, False])
    camera = torch.tensor([False, True, True, False])
    assert route_targets(lidar, camera).tolist() == [LIDAR_EXPERT, CAMERA_EXPERT, FUSION_EXPERT, -100]
    assert expert_availability(lidar, camera).tolist() == [
        [True, False, True],
        [False, True, True],
        [True, True, True],
        [False, False, False],
    ]


def test_router_parameters_are_the_routing_function_only():
    bridge = tiny_bridge()
    router = {id(p) for p in bridge.router_parameters()}
    assert router and router < {id(p) for p in bridge.parameters()}
    experts = {id(p) for p in bridge.experts.parameters()} | {id(p) for p in bridge.compress.parameters()}
    assert not router & experts
    # phase 2's L_route trains exactly these
    out = bridge(random_scene(2, 16))
    target = route_targets(torch.tensor([True, True]), torch.tensor([False, True]))
    torch.nn.functional.cross_entropy(
        out.route_logits.flatten(0, 1), target[:, None].expand(-1, out.route_logits.shape[1]).flatten()
    ).backward()
    with_grad = {id(p) for p in bridge.parameters() if p.grad is not None and p.grad.abs().sum() > 0}
    assert with_grad & router
    assert not with_grad & experts


def _noisy_batch(noisy: str, batch: int, dim: int, embed: torch.Tensor):
    scene = random_scene(batch, dim, lidar_grid=(4, 4), camera_grid=(5, 8))
    target = torch.randn(batch, embed.shape[0])
    informative = (target @ embed)[:, None]
    if noisy == "camera":
        lidar = informative + 0.1 * torch.randn(batch, scene.num_lidar, dim)
        camera = 3.0 * torch.randn(batch, scene.num_camera, dim)
    else:
        lidar = 3.0 * torch.randn(batch, scene.num_lidar, dim)
        camera = informative + 0.1 * torch.randn(batch, scene.num_camera, dim)
    return replace(scene, lidar_tokens=lidar, camera_tokens=camera), target


@pytest.mark.parametrize("windowed, bound", [(False, 0.15), (True, 0.05)])
@pytest.mark.parametrize("noisy, noisy_expert", [("camera", CAMERA_EXPERT), ("lidar", LIDAR_EXPERT)])
def test_router_learns_to_leave_the_noise_expert(noisy, noisy_expert, windowed, bound):
    """Phase 1 ("all"): experts learn to read the target from the tokens; phase 2 ("hard", router only,
    straight-through): a router that starts by sending every query to the noise-only expert moves them off it
    (the experts over every token as the paper builds them, and the windowed-experts departure)."""
    torch.manual_seed(0)
    dim, batch = 16, 8
    bridge = tiny_bridge(
        tasks=TASKS3, routed_tasks=TASKS3, compressed_tokens=1, routing="all", expert_windows=windowed
    ).train()
    head = torch.nn.Linear(32, 4)
    embed = torch.randn(4, dim)
    optimizer = torch.optim.Adam([*bridge.parameters(), *head.parameters()], lr=3e-3)
    for _ in range(60):
        scene, target = _noisy_batch(noisy, batch, dim, embed)
        routed = bridge.route_and_decode(scene)
        loss = (head(routed.expert_outputs) - target[:, None, None]).square().mean()  # every expert, stacked
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    bridge.routing = "hard"
    with torch.no_grad():
        bias = torch.zeros(3)
        bias[noisy_expert] = 2.0
        bridge.router_head[-1].bias.copy_(bias)
    for p in [*bridge.parameters(), *head.parameters()]:
        p.requires_grad_(False)
    for p in bridge.router_parameters():
        p.requires_grad_(True)
    optimizer = torch.optim.Adam(bridge.router_parameters(), lr=3e-3)
    shares = []
    for _ in range(150):
        scene, target = _noisy_batch(noisy, batch, dim, embed)
        routed = bridge.route_and_decode(scene)
        loss = (head(routed.aggregated) - target[:, None]).square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        shares.append((routed.assignment == noisy_expert).float().mean().item())
    assert shares[0] == 1.0
    assert sum(shares[-20:]) / 20 < bound, shares[-20:]


def test_sampled_routing_lays_out_stacked_or_single_expert_samples():
    """Phase-1 augmentation: per sample every branch, or one available expert for all routed queries."""
    from wild_drive.models.bridges.moroformer import EXPERTS, MoRoFormer

    torch.manual_seed(0)
    bridge = MoRoFormer(in_dim=16, d_llm=8, dim=16, heads=2, queries_per_task=4, compressed_tokens=1, expert_layers=1)
    available = torch.tensor([[True, True, True]] * 40 + [[False, True, True]] * 40)  # the last 40: no LiDAR
    branches = bridge.sampled_branches(available)  # (B, 3, Q)
    routed, fixed = bridge.routed_query_index, (bridge.fixed_assignment >= 0).nonzero().squeeze(1)
    stacked = branches.all(dim=(1, 2))
    for b in range(len(available)):
        if stacked[b]:
            continue
        per_query = branches[b].sum(0)  # each query in exactly one branch
        assert (per_query == 1).all()
        chosen = branches[b][:, routed].float().argmax(0)
        assert (chosen == chosen[0]).all(), "one expert for every routed query of a sample"
        assert (branches[b][:, fixed].float().argmax(0) == bridge.fixed_assignment[fixed]).all()
        assert available[b, chosen[0]], "an absent modality's expert is never picked"
    assert 0.1 < stacked.float().mean() < 0.6 and (~stacked).any()
    lidar_picked = [b for b in range(40) if not stacked[b] and branches[b, EXPERTS.index("lidar"), routed].all()]
    assert lidar_picked, "the LiDAR expert is sampled when the LiDAR is present"


@pytest.mark.parametrize("windowed", [False, True])
def test_expert_windows_keep_routed_queries_inside_their_window(windowed):
    """A LiDAR token outside every routed query's eq.-2 window reaches the routed queries' LiDAR-expert
    outputs only without the experts' windows; the fixed-expert tasks always see the whole sequence."""
    torch.manual_seed(0)
    tasks = ("weather", "terrain")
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
        tasks=tasks,
        routed_tasks=("terrain",),
    )
    bridge = MoRoFormer(**kwargs, expert_windows=windowed).eval()
    scene = random_scene(1, 16, lidar_grid=(12, 12))
    local = bridge.router_mask(scene)[0, :, : scene.num_lidar]  # (Q_r, N_l)
    outside = (~local.any(0)).nonzero().squeeze(1)
    assert len(outside) > 0 and local.any(1).all()
    changed = scene.lidar_tokens.clone()
    changed[:, outside] += 5.0 * torch.randn(1, len(outside), scene.lidar_tokens.shape[-1])
    with torch.no_grad():
        before = bridge.route_and_decode(scene).expert_outputs[:, LIDAR_EXPERT]  # (1, Q, C)
        after = bridge.route_and_decode(replace(scene, lidar_tokens=changed)).expert_outputs[:, LIDAR_EXPERT]
    routed = bridge.routed_query_index
    fixed = torch.tensor([q for q in range(bridge.num_queries) if q not in routed.tolist()])
    assert not torch.allclose(before[:, fixed], after[:, fixed])
    assert torch.allclose(before[:, routed], after[:, routed], atol=1e-6) == windowed


def test_token_task_names_the_task_of_each_output_token():
    from wild_drive.batch import TASKS

    bridge = tiny_bridge(tasks=("weather", "terrain", "obstacle"), routed_tasks=("terrain", "obstacle"))
    out = bridge(random_scene(2, 16))
    assert out.token_task.shape == (out.tokens.shape[1],) == (3 * 3 * 2,)
    assert out.token_task.tolist() == [TASKS.index(t) for t in ("weather", "terrain", "obstacle") for _ in range(3 * 2)]


def test_located_fixed_task_keeps_the_router_to_the_routed_queries_and_can_be_windowed():
    """A fixed-expert task in located_tasks gets reference points and windows while the
    router still scores only the routed queries, over the same eq.-2 windows as without it."""
    torch.manual_seed(0)
    tasks = ("weather", "drivable", "terrain")
    plain = tiny_bridge(tasks=tasks, routed_tasks=("terrain",), expert_windows=True).eval()
    located = tiny_bridge(
        tasks=tasks, routed_tasks=("terrain",), located_tasks=("drivable", "terrain"), expert_windows=True
    ).eval()
    located.load_state_dict(plain.state_dict())
    scene = random_scene(2, 16, lidar_grid=(12, 12))
    assert torch.equal(plain.router_mask(scene), located.router_mask(scene))
    assert located.local_windows(scene).shape[1] == 2 * located.queries_per_task
    with torch.no_grad():
        assert torch.allclose(
            plain.route_and_decode(scene).route_logits, located.route_and_decode(scene).route_logits, atol=1e-6
        )
    # the drivable queries (indices 4..7) now see only their windows: a LiDAR token outside all of them is invisible
    local = located.local_windows(scene)[0, : located.queries_per_task, : scene.num_lidar]  # drivable (K, N_l)
    outside = (~local.any(0)).nonzero().squeeze(1)
    changed = scene.lidar_tokens.clone()
    changed[:, outside] += 5.0 * torch.randn(2, len(outside), scene.lidar_tokens.shape[-1])
    with torch.no_grad():
        before = located.route_and_decode(scene).expert_outputs[:, LIDAR_EXPERT]
        after = located.route_and_decode(replace(scene, lidar_tokens=changed)).expert_outputs[:, LIDAR_EXPERT]
    drivable = slice(located.queries_per_task, 2 * located.queries_per_task)
    weather = slice(0, located.queries_per_task)
    assert torch.allclose(before[:, drivable], after[:, drivable], atol=1e-6)
    assert not torch.allclose(before[:, weather], after[:, weather])
    with pytest.raises(ValueError, match="terrain"):
        tiny_bridge(tasks=tasks, routed_tasks=("terrain",), located_tasks=("drivable",))


def test_output_of_decoded_queries_is_the_forward_pass():
    """``output(route_and_decode(scene))`` is what ``forward`` returns (head_reading decodes once and reads both)."""
    torch.manual_seed(0)
    bridge = tiny_bridge(routing="all").eval()
    scene = random_scene(2, 16)
    with torch.no_grad():
        whole, split = bridge(scene), bridge.output(bridge.route_and_decode(scene))
    assert torch.equal(whole.tokens, split.tokens) and torch.equal(whole.mask, split.mask)
    assert torch.equal(whole.route_logits, split.route_logits)
