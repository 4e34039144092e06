"""Test-set report: the model's metrics next to the in-run baselines (majority class, constant velocity)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wild_drive.batch import SLOTS
from wild_drive.metrics.captions import bleu, majority_labels, slot_accuracy, slot_confusion
from wild_drive.training.records import constant_velocity_records, trajectory_metrics


def read_manifest_labels(manifest: Path) -> list[dict[str, str]]:
    with open(manifest) as lines:
        return [json.loads(line)["labels"] for line in lines if line.strip()]


def summarize(records: Sequence[dict], *, train_manifest: Path, horizons: Sequence[float]) -> dict[str, Any]:
    """Per-slot accuracy and confusion, BLEU, FDE / minADE of the model and of the baselines, on ``records``."""
    if not records:
        raise ValueError("no test records to summarise")
    truth = [r["labels"] for r in records]
    majority = majority_labels(read_manifest_labels(train_manifest))
    report: dict[str, Any] = {
        "samples": len(records),
        "planning": trajectory_metrics(records, horizons),
        "baselines": {
            "majority_class": {"slot_accuracy": slot_accuracy([majority] * len(truth), truth)},
            "constant_velocity": {"planning": trajectory_metrics(constant_velocity_records(records, horizons), horizons)},
        },
    }
    if "predicted_caption" in records[0]:
        predicted = [r["predicted_labels"] for r in records]
        report["slot_accuracy"] = slot_accuracy(predicted, truth)
        report["slot_confusion"] = slot_confusion(predicted, truth)
        report["unparsed_captions"] = sum(all(v is None for v in p.values()) for p in predicted)
        report["captioning"] = bleu([r["predicted_caption"] for r in records], [r["caption"] for r in records])
    if "route_counts" in records[0]:
        report["routing_share"] = routing_share(records, lambda r: r["route_counts"])
    if "route_counts_by_task" in records[0]:
        tasks = list(records[0]["route_counts_by_task"])
        report["routing_share_by_task"] = {t: routing_share(records, lambda r, t=t: r["route_counts_by_task"][t]) for t in tasks}
        for condition in ("illumination", "weather"):
            report[f"routing_share_by_{condition}"] = {
                value: {t: routing_share(group, lambda r, t=t: r["route_counts_by_task"][t]) for t in tasks}
                for value, group in _groups(records, condition).items()}
    return report


EXPERT_NAMES = ("lidar", "camera", "fusion")


def routing_share(records: Sequence[dict], counts) -> dict[str, float]:
    """The share of routed queries sent to each expert, ``counts(record) -> [LiDAR, camera, fusion]`` summed over records."""
    totals = [sum(counts(r)[e] for r in records) for e in range(len(EXPERT_NAMES))]
    return dict(zip(EXPERT_NAMES, [t / max(sum(totals), 1) for t in totals]))


def _groups(records: Sequence[dict], key: str) -> dict[str, list[dict]]:
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(str(r[key]), []).append(r)
    return dict(sorted(groups.items()))


def format_table(report: dict[str, Any]) -> str:
    """A plain-text table: one row per approach, per-slot accuracy and planning errors."""
    rows = [("Wild-Drive (tiny)", report.get("slot_accuracy"), report["planning"])]
    rows.append(("majority class", report["baselines"]["majority_class"]["slot_accuracy"], None))
    rows.append(("constant velocity", None, report["baselines"]["constant_velocity"]["planning"]))
    header = ["approach", *SLOTS, "mean", "FDE@10s", "minADE"]
    lines = [" | ".join(header)]
    for name, accuracy, planning in rows:
        cells = [name]
        cells += [f"{100 * accuracy[s]:.1f}" if accuracy else "-" for s in (*SLOTS, "mean")]
        cells += [f"{planning['fde_10s']:.2f}", f"{planning['min_ade']:.2f}"] if planning else ["-", "-"]
        lines.append(" | ".join(cells))
    return "\n".join(lines)
