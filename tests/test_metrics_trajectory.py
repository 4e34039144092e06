"""Masked trajectory metrics: ADE / FDE of the highest-scoring mode, minADE@k / minFDE@k, hit and miss rate at 2 m."""

from __future__ import annotations

import math

import pytest
import torch

from wild_drive.metrics.trajectory import (
    ade_at,
    aggregate,
    fde,
    fde_at,
    hit_rate,
    min_ade,
    min_fde,
    miss_rate,
    top_modes,
)

# Two samples, two modes, four horizons. Target of both: straight ahead 1 m per step.
TARGET = torch.tensor([[[0.0, 1.0], [0.0, 2.0], [0.0, 3.0], [0.0, 4.0]]] * 2)
OFFSET_A = torch.tensor([3.0, 0.0])  # mode A: 3 m to the right everywhere
OFFSET_B = torch.tensor([0.0, 1.0])  # mode B: 1 m ahead everywhere
TRAJS = torch.stack([TARGET + OFFSET_A, TARGET + OFFSET_B], dim=1)  # (2, 2, 4, 2)
LOGITS = torch.tensor([[2.0, 1.0], [0.0, 5.0]])  # sample 0 prefers mode A, sample 1 mode B
PRED = {"trajs": TRAJS, "logits": LOGITS}
MASK = torch.tensor([[True, True, False, False], [True, True, True, True]])


def test_top_modes_orders_by_score():
    best = top_modes(PRED, 1)
    assert torch.equal(best[0, 0], TRAJS[0, 0]) and torch.equal(best[1, 0], TRAJS[1, 1])
    assert top_modes(PRED, 5).shape == (2, 2, 4, 2)  # k beyond M keeps every mode


def test_fde_uses_mode_zero_at_the_last_valid_horizon():
    values, valid = fde(PRED, TARGET, MASK)
    assert values.tolist() == [3.0, 1.0] and valid.tolist() == [True, True]
    assert fde(PRED, TARGET, MASK, squared=True)[0].tolist() == [9.0, 1.0]
    # A displacement beyond the last valid step must not matter.
    moved = TRAJS.clone()
    moved[0, 0, 3] += 100.0
    assert fde({"trajs": moved, "logits": LOGITS}, TARGET, MASK)[0].tolist() == [3.0, 1.0]


def test_fde_at_ten_seconds_is_valid_only_where_the_horizon_exists():
    values, valid = fde_at(PRED, TARGET, MASK, horizon=10.0)
    assert valid.tolist() == [False, True] and float(values[1]) == 1.0
    assert aggregate((values, valid)) == 1.0
    with pytest.raises(ValueError, match="not one of"):
        fde_at(PRED, TARGET, MASK, horizon=3.0)


def test_min_ade_takes_the_best_of_the_top_k():
    assert min_ade(PRED, TARGET, MASK, k=1)[0].tolist() == [3.0, 1.0]
    assert min_ade(PRED, TARGET, MASK, k=2)[0].tolist() == [1.0, 1.0]
    curved = TRAJS.clone()
    curved[1, 1, :, 1] += torch.tensor([0.0, 1.0, 2.0, 3.0])  # mode B errors 1, 2, 3, 4 -> ADE 2.5
    assert min_ade({"trajs": curved, "logits": LOGITS}, TARGET, MASK, k=1)[0][1].item() == 2.5


def test_hit_rate_at_two_metres():
    assert hit_rate(PRED, TARGET, MASK, k=1)[0].tolist() == [0.0, 1.0]
    assert hit_rate(PRED, TARGET, MASK, k=2)[0].tolist() == [1.0, 1.0]
    assert aggregate(hit_rate(PRED, TARGET, MASK, threshold=0.5, k=2)) == 0.0


def test_samples_without_a_valid_step_are_left_out():
    mask = MASK.clone()
    mask[0] = False
    values, valid = min_ade(PRED, TARGET, mask, k=1)
    assert valid.tolist() == [False, True] and aggregate((values, valid)) == 1.0
    assert math.isnan(aggregate(fde(PRED, TARGET, torch.zeros_like(MASK))))


def test_ade_at_each_horizon_averages_the_steps_up_to_it():
    curved = TRAJS.clone()
    curved[1, 1, :, 1] += torch.tensor([0.0, 1.0, 2.0, 3.0])  # sample 1's best mode errs 1, 2, 3, 4 m at 1, 2, 5, 10 s
    pred = {"trajs": curved, "logits": LOGITS}
    by_horizon = {h: ade_at(pred, TARGET, MASK, horizon=h) for h in (1.0, 2.0, 5.0, 10.0)}
    assert [float(by_horizon[h][0][1]) for h in (1.0, 2.0, 5.0, 10.0)] == [1.0, 1.5, 2.0, 2.5]
    assert [bool(by_horizon[h][1][0]) for h in (1.0, 2.0, 5.0, 10.0)] == [
        True,
        True,
        False,
        False,
    ]  # sample 0 ends at 2 s
    assert float(by_horizon[2.0][0][0]) == 3.0
    assert aggregate(by_horizon[2.0]) == pytest.approx((3.0 + 1.5) / 2)
    assert aggregate(by_horizon[10.0]) == 2.5  # sample 0 has no 10 s waypoint
    assert float(fde_at(pred, TARGET, MASK, horizon=5.0, squared=True)[0][1]) == 9.0


def test_min_fde_takes_the_best_end_point_of_the_top_k():
    assert min_fde(PRED, TARGET, MASK, k=1)[0].tolist() == [3.0, 1.0]
    # sample 0 ends at its second step: mode A is 3 m off there, mode B 1 m; what comes after does not count
    moved = TRAJS.clone()
    moved[0, 1, 2:] += 50.0
    assert min_fde({"trajs": moved, "logits": LOGITS}, TARGET, MASK, k=2)[0].tolist() == [1.0, 1.0]


def test_miss_rate_is_the_share_of_samples_without_a_hit():
    assert miss_rate(PRED, TARGET, MASK, k=1)[0].tolist() == [1.0, 0.0]  # sample 0's best mode is 3 m off: a miss
    assert aggregate(miss_rate(PRED, TARGET, MASK, k=1)) == 0.5
    assert aggregate(miss_rate(PRED, TARGET, MASK, k=2)) == 0.0
