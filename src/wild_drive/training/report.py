"""Test-set report: the model's metrics next to the in-run baselines (majority class, constant velocity)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wild_drive.batch import SLOTS
from wild_drive.metrics.captions import bleu, majority_labels, parse_rate, slot_accuracy, slot_confusion, slot_macro_f1
from wild_drive.training.records import constant_velocity_records, trajectory_metrics


def read_manifest_labels(manifest: Path) -> list[dict[str, str]]:
    with open(manifest) as lines:
        return [json.loads(line)["labels"] for line in lines if line.strip()]


CONDITIONS = ("weather", "illumination")


def summarize(
    records: Sequence[dict], *, train_manifest: Path, horizons: Sequence[float], bertscore: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Per-slot accuracy, macro-F1 and confusion, parse rate, BLEU, BERTScore (with ``bertscore``: ``{model,
    num_layers}``, wild_drive.metrics.bertscore), the planning errors of the model and of the baselines on ``records``,
    and the same (bar the confusion) per weather and per illumination (``by_condition``)."""
    if not records:
        raise ValueError("no test records to summarise")
    truth = [r["labels"] for r in records]
    majority = majority_labels(read_manifest_labels(train_manifest))
    report: dict[str, Any] = {
        "samples": len(records),
        "planning": trajectory_metrics(records, horizons),
        "baselines": {
            "majority_class": {"slot_accuracy": slot_accuracy([majority] * len(truth), truth)},
            "constant_velocity": {
                "planning": trajectory_metrics(constant_velocity_records(records, horizons), horizons)
            },
        },
    }
    if "predicted_caption" in records[0]:
        predicted = [r["predicted_labels"] for r in records]
        report["slot_accuracy"] = slot_accuracy(predicted, truth)
        report["slot_confusion"] = slot_confusion(predicted, truth)
        report["unparsed_captions"] = sum(all(v is None for v in p.values()) for p in predicted)
        report["captioning"] = bleu([r["predicted_caption"] for r in records], [r["caption"] for r in records])
        report["slot_macro_f1"] = slot_macro_f1(predicted, truth)
        report["parse_rate"] = parse_rate([r["predicted_caption"] for r in records])
    scores = None
    if "predicted_caption" in records[0] and bertscore is not None:
        from wild_drive.metrics.bertscore import DEFAULT_LAYERS, DEFAULT_MODEL, bert_scores, mean_scores

        model, layers = bertscore.get("model") or DEFAULT_MODEL, int(bertscore.get("num_layers") or DEFAULT_LAYERS)
        scores = bert_scores(
            [r["predicted_caption"] for r in records], [r["caption"] for r in records], model=model, num_layers=layers
        )
        report["bertscore"] = {"model": str(model), "num_layers": layers, **mean_scores(scores)}
    report["by_condition"] = {
        condition: {
            value: _group_summary(records, rows, horizons, scores)
            for value, rows in _group_rows(records, condition).items()
        }
        for condition in CONDITIONS
    }
    if "route_counts" in records[0]:
        report["routing_share"] = routing_share(records, lambda r: r["route_counts"])
    if "route_counts_by_task" in records[0]:
        tasks = list(records[0]["route_counts_by_task"])
        report["routing_share_by_task"] = {
            t: routing_share(records, lambda r, t=t: r["route_counts_by_task"][t]) for t in tasks
        }
        for condition in ("illumination", "weather"):
            report[f"routing_share_by_{condition}"] = {
                value: {t: routing_share(group, lambda r, t=t: r["route_counts_by_task"][t]) for t in tasks}
                for value, group in _groups(records, condition).items()
            }
    return report


EXPERT_NAMES = ("lidar", "camera", "fusion")


def routing_share(records: Sequence[dict], counts) -> dict[str, float]:
    """The share of routed queries sent to each expert, ``counts(record) -> [LiDAR, camera, fusion]`` summed over records."""
    totals = [sum(counts(r)[e] for r in records) for e in range(len(EXPERT_NAMES))]
    return dict(zip(EXPERT_NAMES, [t / max(sum(totals), 1) for t in totals]))


def _group_rows(records: Sequence[dict], key: str) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(records):
        groups.setdefault(str(r[key]), []).append(i)
    return dict(sorted(groups.items()))


def _group_summary(records: Sequence[dict], rows: list[int], horizons: Sequence[float], scores) -> dict[str, Any]:
    """One condition's share of the report: its samples' slot accuracy / macro-F1, BLEU, BERTScore, planning, routing."""
    group = [records[i] for i in rows]
    summary: dict[str, Any] = {"samples": len(group), "planning": trajectory_metrics(group, horizons)}
    if "predicted_caption" in group[0]:
        predicted, truth = [r["predicted_labels"] for r in group], [r["labels"] for r in group]
        summary["slot_accuracy"] = slot_accuracy(predicted, truth)
        summary["slot_macro_f1"] = slot_macro_f1(predicted, truth)
        summary["captioning"] = bleu([r["predicted_caption"] for r in group], [r["caption"] for r in group])
    if scores is not None:
        from wild_drive.metrics.bertscore import mean_scores

        summary["bertscore"] = mean_scores(scores, rows)
    if "route_counts" in group[0]:
        summary["routing_share"] = routing_share(group, lambda r: r["route_counts"])
    return summary


def _groups(records: Sequence[dict], key: str) -> dict[str, list[dict]]:
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(str(r[key]), []).append(r)
    return dict(sorted(groups.items()))


def model_label(components: dict[str, Any]) -> str:
    """The model a checkpoint holds, named by its components' registry names: ``camera + lidar > bridge > llm > planner``."""

    def name(kind: str) -> str | None:
        part = components.get(kind)
        return str(part["name"]) if isinstance(part, dict) and part.get("name") else None

    encoders = " + ".join(n for n in (name("camera_encoder"), name("lidar_encoder")) if n) or "no encoder"
    return " > ".join(n for n in (encoders, name("bridge"), name("llm"), name("planner")) if n)


def model_parameters(module) -> dict[str, dict[str, int]]:
    """Total and trainable parameters per component of a ``WildDriveModule`` (trainable: what its phase updates)."""
    from wild_drive.metrics.params import parameter_counts

    return parameter_counts(module.model, [p for group in module.trainable_modules().values() for p in group])


def format_table(report: dict[str, Any]) -> str:
    """A plain-text table: one row per approach (the model: ``report["model"]``), per-slot accuracy and planning errors."""
    rows = [(str(report.get("model", "model")), report.get("slot_accuracy"), report["planning"])]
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
