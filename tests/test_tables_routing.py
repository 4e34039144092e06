"""The robustness table's routing columns: the share of each routed task's queries sent to each expert, per evaluation
row and per weather / illumination row, read from reports the eval's own ``summarize`` wrote."""

from __future__ import annotations

import json

import pytest
from omegaconf import OmegaConf

from wild_drive.batch import SLOTS
from wild_drive.config import config_dir
from wild_drive.tables.collect import collect
from wild_drive.tables.spec import ROBUSTNESS, ROUTED_TASKS
from wild_drive.training.report import summarize


def _record(weather: str, illumination: str, counts_by_task: dict[str, list[int]]) -> dict:
    labels = {slot: "a" for slot in SLOTS}
    return {
        "weather": weather,
        "illumination": illumination,
        "labels": labels,
        "caption": "Suggestion: stop.",
        "predicted_caption": "Suggestion: stop.",
        "predicted_labels": labels,
        "trajs": [[[1.0, 1.0]]],
        "mode_logits": [0.0],
        "waypoints": [[0.0, 1.0]],
        "waypoint_mask": [True],
        "velocity": [0.0, 1.0],
        "route_counts": [sum(c[e] for c in counts_by_task.values()) for e in range(3)],
        "route_counts_by_task": counts_by_task,
    }


def test_the_routed_tasks_are_the_moroformer_configs():
    for name in ("moroformer", "moroformer_tiny"):
        assert tuple(OmegaConf.load(f"{config_dir()}/bridge/{name}.yaml").routed_tasks) == ROUTED_TASKS


def test_routing_shares_per_task_are_columns_of_each_evaluation_and_condition_row(tmp_path, write_json):
    manifest = tmp_path / "training.jsonl"
    manifest.write_text(json.dumps({"labels": {slot: "a" for slot in SLOTS}}) + "\n")
    # [LiDAR, camera, fusion] queries of each routed task, per frame
    frames = [
        ("rainy", "daylight", {"terrain": [4, 0, 0], "obstacle": [1, 1, 2], "suggestion": [0, 0, 4]}),
        ("rainy", "darkness", {"terrain": [2, 0, 2], "obstacle": [3, 1, 0], "suggestion": [0, 4, 0]}),
        ("sunny", "darkness", {"terrain": [0, 4, 0], "obstacle": [0, 0, 4], "suggestion": [2, 2, 0]}),
    ]
    runs = tmp_path / "runs"
    clean = summarize([_record(*f) for f in frames], train_manifest=manifest, horizons=[1.0])
    write_json(runs / "seed0" / "wild_drive_tiny" / "clean.json", clean)
    dark = summarize(
        [_record(*frames[0][:2], {"terrain": [0, 0, 4], "obstacle": [4, 0, 0], "suggestion": [1, 0, 3]})],
        train_manifest=manifest,
        horizons=[1.0],
    )
    write_json(runs / "seed0" / "wild_drive_tiny" / "camera_blackout.json", dark)

    lines = {(line.row.experiment, line.row.group): line.cells for line in collect(runs, ROBUSTNESS, [0])}
    ours = lines[("wild_drive_tiny", "clean")]
    # terrain over the three frames: LiDAR 6 of 12, camera 4 of 12, fusion 2 of 12
    assert [ours[f"terrain {e} %"].mean for e in ("LiDAR", "camera", "fusion")] == pytest.approx(
        [50.0, 100 / 3, 100 / 6]
    )
    assert ours["obstacle LiDAR %"].mean == pytest.approx(100 * 4 / 12) and ours[
        "suggestion camera %"
    ].mean == pytest.approx(50.0)
    failure = lines[("wild_drive_tiny", "camera_blackout")]
    assert failure["terrain fusion %"].mean == 100.0 and failure["suggestion LiDAR %"].mean == 25.0
    # condition rows: their own frames' shares (rainy: frames 0 and 1; darkness: frames 1 and 2)
    rainy = lines[("wild_drive_tiny", "weather: rainy")]
    assert rainy["terrain LiDAR %"].mean == pytest.approx(75.0) and rainy["suggestion camera %"].mean == pytest.approx(
        50.0
    )
    darkness = lines[("wild_drive_tiny", "illumination: darkness")]
    assert darkness["terrain camera %"].mean == pytest.approx(50.0) and darkness[
        "obstacle fusion %"
    ].mean == pytest.approx(50.0)
    assert rainy["LiDAR %"].mean == pytest.approx(100 * (4 + 1 + 2 + 3) / 24)  # all routed queries of the rainy frames
    assert lines[("qformer_tiny", "clean")]["terrain LiDAR %"].mean is None  # not run: no value, not a zero
