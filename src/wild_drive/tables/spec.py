"""The paper's tables as data: which experiment (``conf/experiment/``) and which evaluation give each row, and which
report values (paths into ``python -m wild_drive.eval``'s JSON) give each column.

A row's ``report`` is where in an evaluation's JSON its values sit: the whole report, a condition's part of the clean one
(``by_condition/weather/rainy``) or an in-run baseline (``baselines/constant_velocity``).
"""

from __future__ import annotations

from dataclasses import dataclass

from wild_drive.batch import SLOTS

SEVERITIES = (3, 5)
FAILURES = ("camera_blackout", "lidar_failure")  # a whole sensor gone (severity 5: every frame)
CORRUPTIONS = (
    "overexposure",
    "gaussian_noise",
    "motion_blur",
    "lens_occlusion",
    "haze",  # camera
    "point_dropout",
    "beam_loss",
    "sparse_beams",
    "crosstalk",
)  # LiDAR


def _evaluations() -> dict[str, list[str]]:
    evaluations = {"clean": [], "shuffled_bridge": ["bridge_tokens=shuffled"]}
    evaluations.update({name: [f"corruption={name}", "severity=5"] for name in FAILURES})
    evaluations.update(
        {f"{name}_s{s}": [f"corruption={name}", f"severity={s}"] for name in CORRUPTIONS for s in SEVERITIES}
    )
    return evaluations


EVALUATIONS = _evaluations()  # name -> eval overrides; RUNS/seedN/EXPERIMENT/NAME.json


@dataclass(frozen=True)
class Row:
    label: str
    experiment: str
    evaluation: str = "clean"
    report: str = ""  # a path inside the evaluation's report ("" the whole of it)
    group: str = ""  # the row's block in a table with several (robustness: the evaluation or condition)


@dataclass(frozen=True)
class Column:
    header: str
    path: str  # a path into the (row's part of the) report, "/" between keys
    scale: float = 1.0  # 100: a fraction shown in %
    digits: int = 1
    # where a weather / illumination row (report ``by_condition/C/V``) finds the value instead, from the report's root,
    # with ``{condition}`` and ``{value}`` filled in ("" the row's part and ``path``, as every other row)
    condition_path: str = ""


@dataclass(frozen=True)
class Table:
    name: str
    title: str
    rows: tuple[Row, ...]
    columns: tuple[Column, ...]
    plot: str  # the header of the column drawn in the table's plot


@dataclass(frozen=True)
class Training:
    """How an experiment's run starts: from the seed's encoder stage, or (``after``) phase 2 alone from another
    experiment's phase-1 checkpoint (the route-target variant)."""

    after: str | None = None


# experiments whose run is not "phase 1 from the encoder stage"
TRAINING = {"wild_drive_tiny_route_loss": Training(after="wild_drive_tiny")}
STAGE_EXPERIMENT = "wild_drive_tiny"  # the encoder stage (phase=encoders) every row of a seed starts from

PARAMS = Column("params (M)", "params/all/total", 1e-6, 2)
SLOT_MEAN = Column("slot acc. %", "slot_accuracy/mean", 100)
FDE10 = Column("FDE@10s (m)", "planning/fde_10s", 1, 2)
EXPERTS = (("lidar", "LiDAR"), ("camera", "camera"), ("fusion", "fusion"))
ROUTING = tuple(Column(f"{name} %", f"routing_share/{expert}", 100, 0) for expert, name in EXPERTS)
ROUTED_TASKS = ("terrain", "obstacle", "suggestion")  # the tasks the MoRo-Former configs route (``routed_tasks``)
# the share of each routed task's queries sent to each expert (the eval report's routing_share_by_task; a condition's
# at routing_share_by_weather / _by_illumination)
ROUTING_BY_TASK = tuple(
    Column(
        f"{task} {name} %",
        f"routing_share_by_task/{task}/{expert}",
        100,
        0,
        condition_path=f"routing_share_by_{{condition}}/{{value}}/{task}/{expert}",
    )
    for task in ROUTED_TASKS
    for expert, name in EXPERTS
)

CAPTIONING = Table(
    "captioning",
    "Captioning on the OR-C2P test split (the paper's comparison, CPU size)",
    rows=(
        Row("Wild-Drive (MoRo-Former, camera + LiDAR)", "wild_drive_tiny"),
        Row("BEV-LLM-like (Q-Former, camera + LiDAR)", "qformer_tiny"),
        Row("LiDAR-LLM-like (Q-Former, LiDAR)", "lidar_only_tiny"),
        Row("LLaVA-like (MLP projector, camera)", "llava_tiny"),
    ),
    columns=(
        Column("B-1", "captioning/bleu1"),
        Column("B-2", "captioning/bleu2"),
        Column("B-4", "captioning/bleu4"),
        Column("BERT-P", "bertscore/precision", 100),
        Column("BERT-F1", "bertscore/f1", 100),
        SLOT_MEAN,
        Column("slot macro-F1 %", "slot_macro_f1/mean", 100),
        Column("parsed %", "parse_rate/parsed", 100),
        PARAMS,
    ),
    plot="slot acc. %",
)

PLANNING = Table(
    "planning",
    "Planning on the OR-C2P test split (mode 0; minADE / minFDE over the 5 best modes)",
    rows=(
        Row("CoverNet (no LLM)", "covernet_tiny"),
        Row("MTP (no LLM)", "mtp_tiny"),
        Row("MultiPath (no LLM)", "multipath_tiny"),
        Row("BEV-LLM-GRU (Q-Former)", "qformer_tiny"),
        Row("Wild-Drive (GRU)", "wild_drive_tiny"),
        Row("constant velocity", "wild_drive_tiny", report="baselines/constant_velocity"),
    ),
    columns=(
        Column("FDE@1s", "planning/fde_1s", 1, 2),
        Column("FDE@2s", "planning/fde_2s", 1, 2),
        Column("FDE@5s", "planning/fde_5s", 1, 2),
        FDE10,
        Column("FDE²@10s (m²)", "planning/fde_10s_sq", 1, 1),
        Column("ADE@10s", "planning/ade_10s", 1, 2),
        Column("minADE@5", "planning/min_ade", 1, 2),
        Column("minFDE@5", "planning/min_fde", 1, 2),
        Column("miss@2m %", "planning/miss_rate_2m", 100, 1),
        PARAMS,
    ),
    plot="FDE@10s (m)",
)

ABLATION = Table(
    "ablation",
    "Ablation: bridges and sensors on the same encoders (30 queries each)",
    rows=(
        Row("camera only, Q-Former", "camera_only_tiny"),
        Row("LiDAR only, Q-Former", "lidar_only_tiny"),
        Row("camera + LiDAR, Q-Former", "qformer_tiny"),
        Row("camera + LiDAR, MoRo-Former", "wild_drive_tiny"),
        Row("majority class", "wild_drive_tiny", report="baselines/majority_class"),
    ),
    columns=(
        *(Column(slot, f"slot_accuracy/{slot}", 100) for slot in SLOTS),
        SLOT_MEAN,
        Column("B-4", "captioning/bleu4"),
        Column("BERT-P", "bertscore/precision", 100),
        FDE10,
    ),
    plot="slot acc. %",
)

ROBUST_MODELS = (
    ("Q-Former", "qformer_tiny"),
    ("Q-Former (phase-1 sensor drop)", "qformer_tiny_sensor_drop"),
    ("MoRo-Former (availability)", "wild_drive_tiny"),
    ("MoRo-Former (route_target=loss)", "wild_drive_tiny_route_loss"),
)


def _robustness_rows() -> tuple[Row, ...]:
    rows = []
    for evaluation in ("clean", *FAILURES, *(f"{c}_s{s}" for c in CORRUPTIONS for s in SEVERITIES)):
        rows += [Row(label, experiment, evaluation, group=evaluation) for label, experiment in ROBUST_MODELS]
    from wild_drive.vocab import vocabularies

    for condition in ("weather", "illumination"):
        for value in vocabularies()[condition]:
            rows += [
                Row(label, experiment, "clean", f"by_condition/{condition}/{value}", group=f"{condition}: {value}")
                for label, experiment in ROBUST_MODELS
            ]
    return tuple(rows)


ROBUSTNESS = Table(
    "robustness",
    "Robustness: clean, each single-sensor failure, each corruption at severity 3 and 5, each condition",
    rows=_robustness_rows(),
    columns=(SLOT_MEAN, FDE10, *ROUTING, *ROUTING_BY_TASK),
    plot="slot acc. %",
)

BRIDGES = Table(
    "bridges",
    "Bridges on the same encoders: per-slot accuracy, own and shuffled bridge tokens, single-sensor failures",
    rows=(
        *(
            Row(label, experiment, evaluation, group=evaluation)
            for label, experiment in ROBUST_MODELS
            for evaluation in ("clean", "shuffled_bridge", *FAILURES)
        ),
        Row("majority class", "wild_drive_tiny", report="baselines/majority_class", group="clean"),
    ),
    columns=(*(Column(slot, f"slot_accuracy/{slot}", 100) for slot in SLOTS), SLOT_MEAN, FDE10, *ROUTING),
    plot="slot acc. %",
)

# MoRo-Former as the paper builds it (wild_drive_tiny) and each departure from it (docs/architecture.md)
VARIANT_MODELS = (
    ("paper (literal)", "wild_drive_tiny"),
    ("windowed experts", "wild_drive_tiny_expert_windows"),
    ("within-task self-attention", "wild_drive_tiny_task_self_attention"),
    ("query identity", "wild_drive_tiny_query_identity"),
    ("no compression", "wild_drive_tiny_no_compression"),
    ("sampled phase-1 layouts", "wild_drive_tiny_sampled_phase1"),
    ("phase-1 sensor drop", "wild_drive_tiny_sensor_drop"),
    ("route_target=loss", "wild_drive_tiny_route_loss"),
    ("routing trained end to end (FusionXDrive)", "wild_drive_tiny_e2e_routing"),
    ("all of them (the prior recipe)", "wild_drive_tiny_prior"),
)

VARIANTS = Table(
    "variants",
    "MoRo-Former variants on the same encoders: the paper's build and each departure, hard-routed",
    rows=tuple(
        Row(label, experiment, evaluation, group=evaluation)
        for label, experiment in VARIANT_MODELS
        for evaluation in ("clean", *FAILURES)
    ),
    columns=(
        *(Column(slot, f"slot_accuracy/{slot}", 100) for slot in SLOTS),
        SLOT_MEAN,
        Column("B-4", "captioning/bleu4"),
        FDE10,
        *ROUTING,
    ),
    plot="slot acc. %",
)

TABLES = {t.name: t for t in (CAPTIONING, PLANNING, ABLATION, ROBUSTNESS, BRIDGES, VARIANTS)}


def table(name: str) -> Table:
    if name not in TABLES:
        raise ValueError(f"unknown table {name!r}; known: {sorted(TABLES)}")
    return TABLES[name]


def jobs(tables: list[Table], evaluations: list[str] | None = None) -> dict[str, list[str]]:
    """Experiment -> the evaluations the tables need of it, in first-use order (``evaluations``: only those)."""
    needed: dict[str, list[str]] = {}
    for t in tables:
        for row in t.rows:
            if evaluations is not None and row.evaluation not in evaluations:
                continue
            if row.evaluation not in EVALUATIONS:
                raise ValueError(f"table {t.name}: row {row.label!r} names unknown evaluation {row.evaluation!r}")
            wanted = needed.setdefault(row.experiment, [])
            if row.evaluation not in wanted:
                wanted.append(row.evaluation)
    for experiment, training in TRAINING.items():  # a row's base experiment trains first
        if experiment in needed and training.after and training.after not in needed:
            needed = {training.after: [], **needed}
    return needed
