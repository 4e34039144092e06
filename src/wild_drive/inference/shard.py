"""Prediction sharded across processes: each rank predicts whole sequences (so a sequence's GIF is one rank's), and the
records are gathered once, on rank 0, in the input's order.

The ranks come from the launcher's environment (``torchrun``, ``srun``: ``RANK`` / ``WORLD_SIZE``, with
``MASTER_ADDR`` / ``MASTER_PORT``); without it the process is the only one and nothing is set up. The gather runs over a
gloo group of CPU objects, whatever device the model is on.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any


def rank_and_world() -> tuple[int, int]:
    """This process's rank and the number of processes (``0, 1`` without a launcher)."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        dist.init_process_group("gloo", rank=int(os.environ["RANK"]), world_size=world)
        return dist.get_rank(), world
    return 0, 1


def by_sequence(sequences: Sequence[str], rank: int, world: int) -> list[int]:
    """The indices of the frames rank ``rank`` of ``world`` predicts: sequences in first-seen order, the k-th to rank
    ``k % world``, each whole."""
    order = list(dict.fromkeys(sequences))
    owner = {name: k % world for k, name in enumerate(order)}
    return [i for i, name in enumerate(sequences) if owner[name] == rank]


def same_everywhere(value: Any, world: int) -> Any:
    """Rank 0's ``value`` on every rank (e.g. the output folder, which Hydra names by each process's start time)."""
    if world == 1:
        return value
    import torch.distributed as dist

    box = [value]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def gather(records: list[tuple[int, dict]], world: int, rank: int) -> list[dict]:
    """Every rank's ``(input index, record)`` pairs, on rank 0 in input order (other ranks get ``[]``)."""
    if world == 1:
        return [record for _, record in sorted(records, key=lambda pair: pair[0])]
    import torch.distributed as dist

    found: list[Any] = [None] * world
    dist.all_gather_object(found, records)
    if rank != 0:
        return []
    return [record for _, record in sorted((pair for part in found for pair in part), key=lambda pair: pair[0])]
