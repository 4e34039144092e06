"""Test records gathered across ranks, once, in the order one process would have made them.

Under DDP Lightning gives each rank a shard of the test loader through a ``DistributedSampler`` without shuffling:
rank ``r`` takes the positions ``r, r + W, r + 2W, ...`` of the sampler's order, the last ones padded with the first
positions again so that every rank runs as many batches. :func:`interleave` undoes that: position ``k * W + r`` is
rank ``r``'s ``k``-th record, and a position past the data set's length is padding, dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def interleave(shards: Sequence[Sequence[Any]], total: int) -> list[Any]:
    """The ranks' records (``shards[r]``, each in its sampler's order) -> at most ``total`` records in one order (fewer
    when the ranks ran fewer batches than the whole split, ``limit_test_batches``)."""
    world, longest = len(shards), max((len(s) for s in shards), default=0)
    return [shards[r][k] for k in range(longest) for r in range(world) if k < len(shards[r]) and k * world + r < total]


def gather_records(records: list[Any], total: int) -> list[Any]:
    """Every rank's ``records`` on every rank, in one order (:func:`interleave`); ``records`` itself without a
    process group of more than one rank."""
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return records
    shards: list[Any] = [None] * dist.get_world_size()
    dist.all_gather_object(shards, records)
    return interleave(shards, total)
