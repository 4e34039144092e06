"""The routing shares of a report: per task, and per task within each illumination and weather."""

from __future__ import annotations

import json

import torch

from wild_drive.batch import SLOTS
from wild_drive.training.records import prediction_records
from wild_drive.training.report import routing_share, summarize


def _record(illumination: str, weather: str, by_task: dict[str, list[int]]) -> dict:
    return {
        "illumination": illumination,
        "weather": weather,
        "route_counts_by_task": by_task,
        "route_counts": [sum(c[e] for c in by_task.values()) for e in range(3)],
    }


def test_shares_per_task_and_condition_are_the_counts_fractions(tmp_path):
    records = [
        _record("night", "clear", {"terrain": [4, 0, 0], "obstacle": [2, 2, 0]}),
        _record("day", "clear", {"terrain": [0, 1, 3], "obstacle": [0, 0, 4]}),
    ]
    assert routing_share(records, lambda r: r["route_counts_by_task"]["terrain"]) == {
        "lidar": 0.5,
        "camera": 0.125,
        "fusion": 0.375,
    }
    labels = {slot: "x" for slot in SLOTS}
    manifest = tmp_path / "training.jsonl"
    manifest.write_text(json.dumps({"labels": labels}) + "\n")
    for r in records:  # what summarize needs besides the routing
        r.update(
            labels=labels,
            trajs=[[[0.0, 0.0]]],
            mode_logits=[0.0],
            waypoints=[[0.0, 0.0]],
            waypoint_mask=[True],
            velocity=[0.0, 0.0],
        )
    report = summarize(records, train_manifest=manifest, horizons=[1.0])
    assert report["routing_share_by_task"]["obstacle"] == {"lidar": 0.25, "camera": 0.25, "fusion": 0.5}
    assert report["routing_share_by_illumination"]["night"]["terrain"] == {"lidar": 1.0, "camera": 0.0, "fusion": 0.0}
    assert report["routing_share_by_weather"]["clear"]["terrain"]["fusion"] == 0.375


def test_records_count_each_routed_tasks_queries(smoke_components, tiny_orc2p):
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset
    from wild_drive.training.model import WildDrive

    torch.manual_seed(0)
    model = WildDrive(**smoke_components("bridge.routing=hard")).eval()
    dataset = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl")
    batch = collate([dataset[0], dataset[1]])
    texts, pred, bridged = model.predict(batch, max_new_tokens=4)
    records = prediction_records(batch, texts, pred, bridged)
    k = model.bridge.queries_per_task
    for record, assignment in zip(records, bridged.route_assignment):
        assert list(record["route_counts_by_task"]) == list(model.bridge.routed_tasks)
        for i, task in enumerate(model.bridge.routed_tasks):  # routed queries are task after task, K each
            expected = torch.bincount(assignment[i * k : (i + 1) * k], minlength=3).tolist()
            assert record["route_counts_by_task"][task] == expected
