"""A report's per-condition metrics, its parameter counts per component and the model's name in its table."""

from __future__ import annotations

import json

import pytest
import torch

from wild_drive.batch import SLOTS
from wild_drive.metrics.params import parameter_counts
from wild_drive.training.report import format_table, model_label, summarize


def _record(weather: str, illumination: str, right: bool, error: float) -> dict:
    labels = {slot: "a" for slot in SLOTS}
    answer = labels if right else {slot: "b" for slot in SLOTS}
    return {
        "weather": weather,
        "illumination": illumination,
        "labels": labels,
        "caption": "Suggestion: stop.",
        "predicted_caption": "Suggestion: stop." if right else "nothing",
        "predicted_labels": answer,
        "trajs": [[[error, 1.0]]],
        "mode_logits": [0.0],
        "waypoints": [[0.0, 1.0]],
        "waypoint_mask": [True],
        "velocity": [0.0, 1.0],
    }


def test_each_condition_is_scored_on_its_own_frames(tmp_path):
    manifest = tmp_path / "training.jsonl"
    manifest.write_text(json.dumps({"labels": {slot: "a" for slot in SLOTS}}) + "\n")
    records = [
        _record("rainy", "day", True, 1.0),
        _record("rainy", "night", False, 3.0),
        _record("sunny", "night", False, 5.0),
        _record("sunny", "night", False, 7.0),
    ]
    for record, counts in zip(records, ([3, 0, 1], [1, 0, 3], [0, 4, 0], [0, 2, 2])):
        record["route_counts"] = counts  # [LiDAR, camera, fusion] queries
    report = summarize(records, train_manifest=manifest, horizons=[1.0])
    rainy, sunny = report["by_condition"]["weather"]["rainy"], report["by_condition"]["weather"]["sunny"]
    assert (rainy["samples"], sunny["samples"]) == (2, 2)
    assert rainy["slot_accuracy"]["mean"] == 0.5 and sunny["slot_accuracy"]["mean"] == 0.0
    assert rainy["planning"]["fde_1s"] == 2.0 and sunny["planning"]["fde_1s"] == 6.0  # (1 + 3) / 2, (5 + 7) / 2
    assert rainy["routing_share"] == {"lidar": 0.5, "camera": 0.0, "fusion": 0.5}
    assert sunny["routing_share"] == {"lidar": 0.0, "camera": 0.75, "fusion": 0.25}
    night = report["by_condition"]["illumination"]["night"]
    assert night["planning"]["fde_1s"] == 5.0 and night["slot_accuracy"]["mean"] == 0.0
    assert report["planning"]["fde_1s_sq"] == pytest.approx((1 + 9 + 25 + 49) / 4)
    assert report["parse_rate"]["parsed"] == 0.0  # "Suggestion: stop." alone is not a whole caption
    assert report["slot_macro_f1"]["mean"] == pytest.approx(2 * 1 / (1 + 4))  # value "a": 1 hit, said once, 4 true


def test_parameters_are_counted_per_component_and_tied_weights_once():
    model = torch.nn.Module()
    model.encoder = torch.nn.Linear(3, 4)  # 16 parameters
    model.head = torch.nn.Sequential(torch.nn.Linear(4, 2), torch.nn.Linear(2, 4))  # 10 + 12
    model.head[1].weight = torch.nn.Parameter(torch.zeros(4, 2))
    model.tied = torch.nn.Module()
    model.tied.weight = model.encoder.weight  # shared: counted in the encoder only
    counts = parameter_counts(model, trainable=list(model.head.parameters()))
    assert counts["encoder"] == {"total": 16, "trainable": 0}
    assert counts["head"] == {"total": 22, "trainable": 22}
    assert counts["tied"] == {"total": 0, "trainable": 0}
    assert counts["all"] == {"total": 38, "trainable": 22}


def test_the_table_names_the_model_the_checkpoint_holds():
    components = {
        "camera_encoder": None,
        "lidar_encoder": {"name": "voxelnet"},
        "bridge": {"name": "qformer"},
        "llm": {"name": "qwen2"},
        "planner": {"name": "gru"},
    }
    label = model_label(components)
    assert label == "voxelnet > qformer > qwen2 > gru"
    planning = {"fde_10s": 1.0, "min_ade": 2.0}
    report = {
        "model": label,
        "planning": planning,
        "baselines": {"majority_class": {"slot_accuracy": None}, "constant_velocity": {"planning": planning}},
    }
    first_row = format_table(report).splitlines()[1]
    assert first_row.startswith(label + " | ") and "Wild-Drive" not in format_table(report)
