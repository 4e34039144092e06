"""MoRo-Former's token compression: what each way keeps of a branch's queries, masks."""

from __future__ import annotations

import pytest
import torch

from _scenes import random_scene
from wild_drive.models.bridges.compression import COMPRESSIONS, build_compression
from wild_drive.models.bridges.moroformer import MoRoFormer

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py

SIZES = dict(tasks=2, branches=3, queries=4, tokens=2, dim=16, heads=2)


def sizes(name: str) -> dict:
    """``none`` keeps every query as a token: as many tokens as queries."""
    return {**SIZES, "tokens": SIZES["queries"]} if name == "none" else SIZES


def compression(name: str):
    torch.manual_seed(0)
    return build_compression(name, **sizes(name)).eval()


def branch_values(batch: int = 2):
    torch.manual_seed(1)
    values = torch.randn(batch, SIZES["tasks"], SIZES["branches"], SIZES["queries"], SIZES["dim"])  # (B, T, E, K, C)
    return values, torch.ones(values.shape[:-1], dtype=torch.bool)


@pytest.mark.parametrize("name", sorted(COMPRESSIONS))
def test_shape_and_a_masked_query_contributes_nothing(name):
    module = compression(name)
    values, mask = branch_values()
    mask[:, :, :, 1] = False
    changed = values.clone()
    changed[:, :, :, 1] = torch.randn_like(changed[:, :, :, 1]) * 50
    with torch.no_grad():
        out, out_changed = module(values, mask), module(changed, mask)
    assert out.shape == (2, SIZES["tasks"], SIZES["branches"], sizes(name)["tokens"], SIZES["dim"])
    torch.testing.assert_close(out, out_changed)
    # an unmasked query does matter
    changed[:, :, :, 0] += 5
    with torch.no_grad():
        assert not torch.allclose(module(changed, mask), out)


def test_attention_pools_a_branch_blind_to_which_query_saw_what():
    """The seeds' attention is a weighted sum over the branch's queries: swapping two queries changes nothing."""
    values, mask = branch_values()
    swapped = values.clone()
    swapped[..., [0, 2], :] = values[..., [2, 0], :]
    with torch.no_grad():
        seeds = compression("attention")
        torch.testing.assert_close(seeds(swapped, mask), seeds(values, mask))


def test_none_keeps_each_query_as_its_own_token():
    values, mask = branch_values()
    mask[:, 0, 1, 2] = False
    out = compression("none")(values, mask)
    torch.testing.assert_close(out, values * mask[..., None])
    assert out[:, 0, 1, 2].abs().sum() == 0 and out[:, 0, 1, 3].abs().sum() > 0


@pytest.mark.parametrize("name", sorted(COMPRESSIONS))
def test_token_mask_names_the_tokens_that_exist(name):
    _, mask = branch_values()
    mask[:, 0, 1] = False  # a branch with no query: none of its tokens exist
    mask[:, 1, 2, 1:] = False  # a branch with one query left
    tokens = compression(name).token_mask(mask)
    assert tokens.shape == (2, SIZES["tasks"], SIZES["branches"], sizes(name)["tokens"])
    assert not tokens[:, 0, 1].any() and tokens[:, 0, 0].all()
    if name == "none":  # each token is its query
        assert torch.equal(tokens, mask)
    else:  # a pooled token exists while any query is in its branch
        assert tokens[:, 1, 2].all()


def test_moroformer_without_compression_masks_the_queries_routed_elsewhere():
    """A router that splits a task's queries between experts: with ``none`` each query's token exists in its own
    expert's branch only (a pooling compression keeps the whole branch's tokens)."""
    from dataclasses import replace

    from torch.nn import functional as F

    torch.manual_seed(0)
    bridge = MoRoFormer(
        in_dim=16,
        d_llm=8,
        dim=16,
        heads=2,
        queries_per_task=4,
        expert_layers=1,
        compressed_tokens=4,
        compression="none",
        routing="hard",
    ).eval()
    with torch.no_grad():
        routed = bridge.route_and_decode(random_scene(2, 16))
        assignment = (torch.arange(bridge.num_queries) % 3)[None].expand(2, -1)  # query i -> expert i mod 3
        onehot = F.one_hot(assignment, 3).permute(0, 2, 1)  # (B, 3, Q)
        split = replace(
            routed,
            assignment=assignment,
            branch_inputs=routed.aggregated[:, None] * onehot[..., None],
            branch_mask=onehot.bool(),
        )
        out = bridge.output(split)
    assert out.mask.shape == (2, 5 * 3 * 4)
    assert out.mask.sum(1).tolist() == [bridge.num_queries] * 2  # one token per query
    assert out.tokens[~out.mask].abs().sum() == 0 and out.tokens[out.mask].abs().sum(-1).gt(0).all()


def test_none_needs_as_many_tokens_as_queries():
    with pytest.raises(ValueError, match=r"compressed_tokens \(2\) must equal queries_per_task \(4\)"):
        build_compression("none", **SIZES)


def test_unknown_compression_is_named():
    with pytest.raises(ValueError, match="compression must be one of"):
        build_compression("mean", **SIZES)
