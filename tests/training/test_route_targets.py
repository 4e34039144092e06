"""``route_target=loss``: per routed task, the expert whose tokens give the frozen LLM the highest likelihood of that
task's answer, never an expert whose modality the sample lacks; phase 2 trains the router on it."""

from __future__ import annotations

import pytest
import torch

from wild_drive.batch import TASKS
from wild_drive.training.module import WildDriveModule, route_loss
from wild_drive.training.route_targets import loss_route_targets, per_query_targets


@pytest.fixture(scope="module")
def batch(tiny_orc2p):
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset

    dataset = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl")
    return collate([dataset[i] for i in range(4)])


@pytest.fixture(scope="module")
def module(smoke_components):
    torch.manual_seed(0)
    return WildDriveModule(components=smoke_components(), phase=2, route_target="loss").eval()


def test_the_target_is_the_expert_the_llm_scores_highest(module, batch, monkeypatch):
    model = module.model
    calls = []
    tasks = len(model.bridge.routed_tasks)

    def scores(prefix, mask, texts, *, given=""):  # a stand-in LLM: the tokens' sum, scaled by a factor per task
        calls.append(texts)  # called expert after expert, each with the routed tasks in order
        return prefix.float().sum((1, 2)) * (1 + (len(calls) - 1) % tasks)

    monkeypatch.setattr(model.llm, "text_log_likelihood", scores)
    bridge = model.bridge
    with torch.no_grad():
        routed = bridge.route_and_decode(model.encode(batch))
    targets = loss_route_targets(model, batch, routed)
    assert targets.shape == (batch.size, len(bridge.routed_tasks))
    with torch.no_grad():
        sums = torch.stack([bridge.with_expert(routed, e).tokens.float().sum((1, 2)) for e in range(3)], -1)  # (B, 3)
    assert torch.equal(
        targets, sums.argmax(-1)[:, None].expand_as(targets)
    )  # a task's factor is the same for every expert
    assert len(calls) == 3 * len(bridge.routed_tasks)


def test_an_absent_modalitys_expert_is_never_the_target(module, batch):
    batch.lidar_present[:2] = False  # the first two samples without LiDAR, the others without camera
    batch.camera_present[2:] = False
    with torch.no_grad():
        routed = module.model.bridge.route_and_decode(module.model.encode(batch))
    targets = loss_route_targets(module.model, batch, routed)
    assert (targets[:2] != 0).all() and (targets[2:] != 1).all()
    batch.lidar_present[:] = True
    batch.camera_present[:] = True


def test_phase_two_learns_the_targets_per_task(module, batch):
    bridge = module.model.bridge
    logits = torch.zeros(2, len(bridge.route_task), 3, requires_grad=True)
    targets = torch.tensor([[0, 1, 2], [2, 2, 0]])[:, : len(bridge.routed_tasks)]
    loss, accuracy = route_loss(logits, per_query_targets(bridge.route_task, bridge.routed_tasks, targets))
    assert torch.isclose(loss, torch.log(torch.tensor(3.0)))  # uniform logits: CE = log 3
    loss.backward()
    k = bridge.queries_per_task
    for i, task in enumerate(bridge.routed_tasks):  # each task's queries are pulled towards its own target
        assert TASKS[int(bridge.route_task[i * k])] == task
        assert (logits.grad[0, i * k : (i + 1) * k, targets[0, i]] < 0).all()
    module.train()
    step = module._losses(batch, "train")
    assert torch.isfinite(step)
    step.backward()
    assert all(p.grad is not None for p in bridge.router_parameters())
