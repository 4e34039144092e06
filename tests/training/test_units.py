"""Pure pieces of training and evaluation: routing targets and loss, sampler, pooling, reports."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import torch

from wild_drive.batch import SLOTS
from wild_drive.metrics.captions import UNREAD, bleu, majority_labels, slot_accuracy, slot_confusion
from wild_drive.training.model import pool_scene
from wild_drive.training.module import availability_targets, route_loss
from wild_drive.training.records import constant_velocity_records
from wild_drive.training.sampler import EpochSeededSampler


def test_availability_targets_follow_the_router_order():
    batch = SimpleNamespace(camera_present=torch.tensor([1, 0, 1]), lidar_present=torch.tensor([0, 1, 1]))
    assert availability_targets(batch).tolist() == [1, 0, 2]  # camera-only, LiDAR-only, both
    with pytest.raises(ValueError, match="neither camera nor LiDAR"):
        availability_targets(SimpleNamespace(camera_present=torch.tensor([0]), lidar_present=torch.tensor([0])))


def test_route_loss_is_cross_entropy_over_every_query():
    logits = torch.tensor([[[5.0, 0.0, 0.0], [0.0, 5.0, 0.0]]])  # (1, 2, 3)
    loss, accuracy = route_loss(logits, torch.tensor([0]))
    expected = 0.5 * (
        torch.log(1 + 2 * torch.exp(torch.tensor(-5.0)))
        + (5 + torch.log(torch.exp(torch.tensor(-5.0)) + 1 + torch.exp(torch.tensor(-5.0))))
    )
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    assert accuracy.item() == pytest.approx(0.5)


def test_sampler_order_depends_only_on_seed_and_epoch():
    a, b = EpochSeededSampler(50, seed=3), EpochSeededSampler(50, seed=3)
    a.set_epoch(4)
    b.set_epoch(4)
    assert list(a) == list(b) and sorted(a) == list(range(50))
    b.set_epoch(5)
    assert list(a) != list(b)
    assert list(EpochSeededSampler(5, seed=0, shuffle=False)) == [0, 1, 2, 3, 4]


def test_pool_scene_ignores_masked_tokens():
    tokens = torch.tensor([[[1.0, 1.0], [3.0, 3.0], [100.0, 100.0]]])
    scene = SimpleNamespace(fused_tokens=tokens, fused_valid=torch.tensor([[True, True, False]]))
    assert pool_scene(scene).tolist() == [[2.0, 2.0]]


def _labels(**overrides):
    base = {slot: "x" for slot in SLOTS}
    return {**base, **overrides}


def test_slot_accuracy_and_majority():
    truth = [_labels(weather="sunny"), _labels(weather="rainy"), _labels(weather="sunny")]
    majority = majority_labels(truth)
    assert majority["weather"] == "sunny"
    scores = slot_accuracy([majority] * 3, truth)
    assert scores["weather"] == pytest.approx(2 / 3) and scores["terrain"] == 1.0
    unparsed = slot_accuracy([None, {**truth[1], "weather": None}, truth[2]], truth)
    assert unparsed["weather"] == pytest.approx(1 / 3) and unparsed["terrain"] == pytest.approx(2 / 3)


def test_slot_confusion_counts_each_answer_under_its_true_value():
    truth = [_labels(weather="sunny"), _labels(weather="rainy"), _labels(weather="sunny"), _labels(weather="sunny")]
    predicted = [_labels(weather="sunny"), _labels(weather="sunny"), None, {**truth[3], "weather": None}]
    table = slot_confusion(predicted, truth)
    assert table["weather"] == {"rainy": {"sunny": 1}, "sunny": {"sunny": 1, UNREAD: 2}}
    assert table["terrain"] == {"x": {"x": 3, UNREAD: 1}}
    accuracy = slot_accuracy(predicted, truth)
    for slot, rows in table.items():  # the diagonal is the accuracy
        assert sum(row.get(value, 0) for value, row in rows.items()) / len(truth) == pytest.approx(accuracy[slot])
    with pytest.raises(ValueError, match="3 predictions for 4"):
        slot_confusion(predicted[:3], truth)


def test_bleu_is_100_for_identical_and_lower_otherwise():
    same = bleu(["the track is clear ahead"], ["the track is clear ahead"])
    assert same["bleu1"] == pytest.approx(100.0) and same["bleu4"] == pytest.approx(100.0)
    assert bleu(["the track is blocked"], ["the track is clear ahead"])["bleu1"] < 100.0


def test_constant_velocity_baseline_extrapolates_the_velocity():
    record = {"velocity": [0.5, 2.0], "trajs": [], "mode_logits": []}
    traj = constant_velocity_records([record], (1.0, 2.0, 5.0, 10.0))[0]["trajs"]
    assert torch.tensor(traj).shape == (1, 4, 2)
    assert traj[0][3] == [5.0, 20.0]
    json.dumps(traj)
