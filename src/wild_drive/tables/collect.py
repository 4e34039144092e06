"""A runs folder (:mod:`wild_drive.tables.protocol`'s layout, made by the suite or by table multiruns) -> each table's
lines: per row the mean and standard deviation over the seeds that have it, and for the seeds that do not, why (a failed
job, or a job not run yet); which multirun jobs the folder holds (their ``.hydra/``); and the code revisions and data
fingerprints its pieces come from, so that a folder mixing them is refused."""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from wild_drive.tables.protocol import evaluated, read_json
from wild_drive.tables.spec import TRAINING, Column, Row, Table

NOT_RUN = "not run"
NO_FRAMES = "no test frames with"  # a condition row whose evaluation had none of its frames: not a failure


@dataclass(frozen=True)
class Cell:
    mean: float | None
    std: float | None  # sample standard deviation over the seeds (None with one seed)
    n: int


@dataclass
class Line:
    row: Row
    cells: dict[str, Cell]
    seeds: list[int]  # the seeds whose values are in the cells
    problems: dict[int, str] = field(default_factory=dict)  # seed -> why it has none

    @property
    def status(self) -> str:
        if not self.problems:
            return "ok"
        reasons = sorted(set(self.problems.values()))
        failed = any(r != NOT_RUN and not r.startswith(NO_FRAMES) for r in reasons)
        if not self.seeds:
            return ("FAILED: " if failed else "") + "; ".join(reasons)
        missing = ", ".join(f"seed {s}: {why}" for s, why in sorted(self.problems.items()))
        return f"{'PARTIAL' if failed else 'partial'} ({len(self.seeds)} of {len(self.seeds) + len(self.problems)} seeds; {missing})"


def dig(report: dict[str, Any], path: str) -> Any:
    """The value at ``path`` ("a/b/c") in a nested dict, None where a key is missing."""
    value: Any = report
    for key in filter(None, path.split("/")):
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def _failure(path: Path) -> str | None:
    marker = read_json(path)
    if marker is None:
        return None
    return str(marker.get("error", "failed")).splitlines()[0][:200]


def row_report(runs: Path, seed: int, row: Row) -> tuple[dict[str, Any] | None, str | None]:
    """The row's part of one seed's evaluation report, or ``(None, why not)``."""
    root = Path(runs) / f"seed{seed}"
    experiment = root / row.experiment
    output = experiment / f"{row.evaluation}.json"
    if evaluated(output):
        part = dig(read_json(output), row.report)
        if not isinstance(part, dict):
            if row.report.startswith("by_condition/"):  # the split has no frame of that weather / illumination
                return None, f"{NO_FRAMES} {' '.join(row.report.split('/')[1:])}"
            return None, f"{output.name} has no {row.report!r}"
        return part, None
    checks = [
        (experiment / f"{row.evaluation}.failed.json", f"evaluation {row.evaluation} failed"),
        (experiment / "train" / "failed.json", "training failed"),
        (root / "encoders" / "failed.json", "encoder stage failed"),
    ]
    after = TRAINING.get(row.experiment)
    if after is not None and after.after:
        checks.append((root / after.after / "train" / "failed.json", f"its base {after.after} failed"))
    for marker, what in checks:
        error = _failure(marker)
        if error is not None:
            return None, f"{what}: {error}"
    return None, NOT_RUN


def column_value(report: dict[str, Any], part: dict[str, Any], row: Row, column: Column) -> Any:
    """``column``'s value for ``row``: at its path in the row's part of the report, or for a condition row
    (``by_condition/C/V``) of a column with a ``condition_path``, there from the report's root."""
    if column.condition_path and row.report.startswith("by_condition/"):
        _, condition, value = row.report.split("/", 2)
        return dig(report, column.condition_path.format(condition=condition, value=value))
    return dig(part, column.path)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(float(value)):
        return None
    return float(value)


def collect(runs: Path, table: Table, seeds: list[int]) -> list[Line]:
    """One line per row of ``table``: each column's mean +- std over ``seeds`` (a value missing in a report, such as
    the captions of a planner without an LLM, is left out of its cell)."""
    lines = []
    for row in table.rows:
        parts, roots, problems = {}, {}, {}
        from_root = row.report.startswith("by_condition/") and any(c.condition_path for c in table.columns)
        for seed in seeds:
            part, problem = row_report(runs, seed, row)
            if part is None:
                problems[seed] = problem
            else:
                parts[seed] = part
                roots[seed] = (
                    read_json(Path(runs) / f"seed{seed}" / row.experiment / f"{row.evaluation}.json")
                    if from_root
                    else part
                )
        cells = {}
        for column in table.columns:
            found = (_number(column_value(roots[seed], part, row, column)) for seed, part in parts.items())
            values = [v * column.scale for v in found if v is not None]
            cells[column.header] = Cell(
                statistics.fmean(values) if values else None,
                statistics.stdev(values) if len(values) > 1 else None,
                len(values),
            )
        lines.append(Line(row, cells, sorted(parts), problems))
    return lines


def scorers(runs: Path, table: Table, seeds: list[int]) -> list[str]:
    """The BERTScore models (``model, layer N``) of the reports behind ``table``'s rows."""
    found = set()
    for row in table.rows:
        for seed in seeds:
            part, _ = row_report(runs, seed, row)
            report = read_json(Path(runs) / f"seed{seed}" / row.experiment / f"{row.evaluation}.json") if part else None
            if report and isinstance(report.get("bertscore"), dict):
                found.add(f"{report['bertscore'].get('model')}, layer {report['bertscore'].get('num_layers')}")
    return sorted(found)


def invocations(runs: Path) -> list[dict[str, Any]]:
    """Each suite invocation recorded in ``RUNS/suite.jsonl`` (oldest first)."""
    path = Path(runs) / "suite.jsonl"
    if not path.is_file():
        return []
    found = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                found.append(json.loads(line))
            except ValueError as error:
                raise ValueError(f"{path}: line {number} is not JSON ({error})") from error
    return found


@dataclass(frozen=True)
class Job:
    """One job of a table multirun, as its Hydra folder's ``.hydra/`` records it."""

    folder: Path
    table: str
    experiment: str
    seed: int
    overrides: tuple[str, ...]  # its command-line overrides (the swept values included)


def multirun_jobs(runs: Path) -> list[Job]:
    """The table multirun jobs under ``runs``: each Hydra job folder whose ``.hydra/config.yaml`` has a ``table``."""
    found = []
    for config_file in sorted(Path(runs).glob("**/.hydra/config.yaml")):
        try:
            config = OmegaConf.load(config_file)
            overrides = [str(o) for o in OmegaConf.load(config_file.with_name("overrides.yaml"))]
        except (OSError, ValueError) as error:
            raise ValueError(f"{config_file.parent}: unreadable Hydra record ({error})") from error
        if not OmegaConf.is_dict(config.get("table")) or "name" not in config.table:
            continue  # a multirun job of another kind (an ablation over bridges, ...)
        experiment = next((o.split("=", 1)[1] for o in overrides if o.lstrip("+").startswith("experiment=")), None)
        if experiment is None:
            raise ValueError(f"{config_file.parent}: a table job without +experiment=... in its overrides.yaml")
        found.append(
            Job(config_file.parent.parent, str(config.table.name), experiment, int(config.seed), tuple(overrides))
        )
    return found


def multirun_commands(jobs: list[Job]) -> list[str]:
    """Per table, the multirun command its jobs came from: their shared overrides, the seeds and experiments swept."""
    commands = []
    for name in dict.fromkeys(job.table for job in jobs):
        mine = [job for job in jobs if job.table == name]
        swept = ("+experiment=", "experiment=", "seed=")
        rest = [o for o in mine[0].overrides if not o.startswith(swept)]
        seeds = ",".join(str(s) for s in sorted({job.seed for job in mine}))
        experiments = ",".join(dict.fromkeys(job.experiment for job in mine))
        commands.append(
            " ".join(
                [
                    "python -m wild_drive.train --multirun",
                    *rest,
                    f"seed={seeds}",
                    f"(jobs of +experiment={experiments})",
                ]
            )
        )
    return commands


def provenance(runs: Path, tables: list[Table], seeds: list[int]) -> dict[str, dict[str, list[str]]]:
    """``{"code revision": {value: [pieces]}, "data fingerprint": {...}}`` over the pieces behind ``tables``' rows for
    ``seeds``: each evaluation report's ``fingerprint`` and each training's and stage's ``fingerprint.json`` (the
    code's digest, :func:`wild_drive.fingerprint.code_revision`, and the benchmark's)."""
    runs = Path(runs)
    files = {}
    for seed in seeds:
        root = runs / f"seed{seed}"
        files[root / "encoders" / "fingerprint.json"] = None
        for table in tables:
            for row in table.rows:
                after = TRAINING.get(row.experiment)
                for experiment in (row.experiment, *([after.after] if after and after.after else [])):
                    files[root / experiment / "train" / "fingerprint.json"] = None
                files[root / row.experiment / f"{row.evaluation}.json"] = None
    found: dict[str, dict[str, list[str]]] = {"code revision": {}, "data fingerprint": {}}
    for path in files:
        record = read_json(path)
        if record is None:
            continue
        made_by = record.get("fingerprint", record) if path.name != "fingerprint.json" else record
        if not isinstance(made_by, dict) or "code" not in made_by:
            continue
        name = str(path.relative_to(runs))
        found["code revision"].setdefault(str(made_by.get("code")), []).append(name)
        data = (made_by.get("inputs") or {}).get("manifests")
        found["data fingerprint"].setdefault(str(data), []).append(name)
    return found


class MixedRunsError(ValueError):
    """A runs folder whose pieces come from different code revisions or data fingerprints."""


def check_provenance(runs: Path, found: dict[str, dict[str, list[str]]]) -> None:
    """Refuse (``MixedRunsError``, naming the folder and pieces of each kind) a folder with more than one code revision
    or data fingerprint in ``found`` (:func:`provenance`)."""
    problems = []
    for what, values in found.items():
        if len(values) > 1:
            kinds = "; ".join(
                f"{value}: {', '.join(names[:3])}" + (f" and {len(names) - 3} more" if len(names) > 3 else "")
                for value, names in values.items()
            )
            problems.append(f"{len(values)} {what}s ({kinds})")
        # one value (or none recorded): nothing to refuse
    if problems:
        raise MixedRunsError(
            f"{runs}: its jobs come from {' and '.join(problems)}; a table mixes no runs of different "
            "code or data (rerun the stale ones, or pass --allow-mixed to write it anyway)"
        )
