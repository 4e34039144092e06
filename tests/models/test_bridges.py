"""Bridge shapes at the CPU-default and paper sizes (paper sizes: random input, forward only)."""

from __future__ import annotations

import pytest
import torch

from _scenes import random_scene
from wild_drive import registry

TINY = {
    "mlp": {"name": "mlp", "lidar_pool": 2, "camera_pool": 2},
    "qformer_tiny": {"name": "qformer", "dim": 64, "heads": 4, "num_queries": 40, "layers": 2},
    "moroformer_tiny": {
        "name": "moroformer",
        "dim": 64,
        "heads": 4,
        "queries_per_task": 8,
        "expert_layers": 1,
        "compressed_tokens": 2,
    },
    # every query a token (moroformer_tiny.yaml's compression)
    "moroformer_tiny_none": {
        "name": "moroformer",
        "dim": 64,
        "heads": 4,
        "queries_per_task": 8,
        "expert_layers": 1,
        "compressed_tokens": 8,
        "compression": "none",
    },
}
PAPER = {
    "mlp": {"name": "mlp", "lidar_pool": 2, "camera_pool": 2},
    "qformer": {"name": "qformer", "dim": 256, "heads": 8, "num_queries": 320, "layers": 4},
    "moroformer": {
        "name": "moroformer",
        "dim": 256,
        "heads": 8,
        "queries_per_task": 64,
        "expert_layers": 2,
        "compressed_tokens": 8,
    },
}


def expected_tokens(cfg, scene) -> int:
    if cfg["name"] == "mlp":
        (hl, wl), (hc, wc) = scene.lidar_grid, scene.camera_grid
        return -(-hl // 2) * -(-wl // 2) + -(-hc // 2) * -(-wc // 2)
    if cfg["name"] == "qformer":
        return cfg["num_queries"]
    return 5 * 3 * cfg["compressed_tokens"]


@pytest.mark.parametrize("key", list(TINY))
def test_tiny_bridge_shapes(key):
    cfg = TINY[key]
    scene = random_scene(2, 128, lidar_grid=(24, 24), camera_grid=(9, 16))
    bridge = registry.build("bridge", cfg, in_dim=128, d_llm=96)
    out = bridge(scene)
    n = expected_tokens(cfg, scene)
    assert out.tokens.shape == (2, n, 96) and out.mask.shape == (2, n) and out.mask.dtype == torch.bool
    assert out.mask.all()
    out.tokens.sum().backward()
    # in phase-1 ("all") mode every parameter but the router's learns from the tokens
    without_grad = {n for n, p in bridge.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0}
    assert {n.split(".")[0] for n in without_grad} <= {"router_blocks", "router_head"}, without_grad
    if cfg["name"] == "moroformer":
        assert out.route_logits.shape == (2, 3 * 8, 3) and out.route_assignment.shape == (2, 3 * 8)


@pytest.mark.parametrize("key", list(PAPER))
def test_paper_bridge_shapes(key):
    cfg = PAPER[key]
    # voxelnet.yaml's 30 x 40 BEV (1.6 m cells over 48 x 64 m) and DINOv3 on a 640 x 352 image (22 x 40 patches)
    scene = random_scene(1, 256, lidar_grid=(30, 40), camera_grid=(22, 40), point_cloud_range=(-32, -16, -3, 32, 32, 1))
    bridge = registry.build("bridge", cfg, in_dim=256, d_llm=896).eval()
    with torch.no_grad():
        out = bridge(scene)
    n = expected_tokens(cfg, scene)
    assert out.tokens.shape == (1, n, 896) and torch.isfinite(out.tokens).all()
    if cfg["name"] == "moroformer":
        assert bridge.num_queries == 320
        assert out.route_logits.shape == (1, 3 * 64, 3)


def test_mlp_masks_an_absent_modality():
    scene = random_scene(2, 32, lidar_grid=(4, 4), camera_grid=(3, 4), camera_present=torch.tensor([True, False]))
    out = registry.build("bridge", {"name": "mlp"}, in_dim=32, d_llm=8)(scene)
    assert out.mask[0].all()
    assert out.mask[1, :4].all() and not out.mask[1, 4:].any()
    assert (out.tokens[1, 4:] == 0).all()


def test_qformer_ignores_masked_tokens():
    torch.manual_seed(0)
    scene = random_scene(1, 32, lidar_grid=(4, 4), camera_grid=(3, 4), camera_present=torch.tensor([False]))
    bridge = registry.build(
        "bridge", {"name": "qformer", "dim": 32, "heads": 2, "num_queries": 6, "layers": 2}, in_dim=32, d_llm=8
    ).eval()
    from dataclasses import replace

    other = replace(scene, camera_tokens=torch.randn_like(scene.camera_tokens) * 10)
    with torch.no_grad():
        torch.testing.assert_close(bridge(scene).tokens, bridge(other).tokens)


def test_token_positions_place_each_fused_token_on_its_own_grid():
    scene = random_scene(batch=1, lidar_grid=(6, 6), camera_grid=(9, 16))
    places = scene.token_positions()  # (36 + 144, 3)
    assert places.shape == (36 + 144, 3)
    assert (places[:, :2] > 0).all() and (places[:, :2] < 1).all()
    assert places[:36, 2].eq(0).all() and places[36:, 2].eq(1).all()  # LiDAR, then camera
    # the first LiDAR cell is the grid's top-left, the last camera cell its bottom-right
    assert torch.allclose(places[0, :2], torch.tensor([0.5 / 6, 0.5 / 6]))
    assert torch.allclose(places[-1, :2], torch.tensor([8.5 / 9, 15.5 / 16]))
    camera_only = random_scene(batch=1, lidar_grid=None, camera_grid=(9, 16)).token_positions()
    assert camera_only.shape == (144, 3) and camera_only[:, 2].eq(1).all()


def test_moroformer_group_embedding_is_added_to_every_query_of_its_task():
    """Eq. 1: ``q~_{t,k} = q_{t,k} + E_g[t]``, checked query by query."""
    torch.manual_seed(0)
    bridge = registry.build(
        "bridge",
        {
            "name": "moroformer",
            "dim": 32,
            "heads": 2,
            "queries_per_task": 4,
            "expert_layers": 1,
            "compressed_tokens": 2,
        },
        in_dim=16,
        d_llm=24,
    )
    grouped = bridge.grouped_queries()
    for q in range(bridge.num_queries):
        torch.testing.assert_close(grouped[q], bridge.queries[q] + bridge.group_embed[q // 4])
    assert isinstance(bridge.group_embed, torch.nn.Parameter) and bridge.group_embed.shape == (5, 32)


def test_moroformer_unknown_fixed_expert_is_named():
    with pytest.raises(ValueError, match="fixed_expert"):
        registry.build(
            "bridge",
            {"name": "moroformer", "dim": 32, "heads": 2, "queries_per_task": 4, "fixed_expert": "radar"},
            in_dim=16,
            d_llm=24,
        )
