"""``python -m wild_drive.tables.suite --tables captioning planning ablation robustness --seeds 0 1 2``: every run the
tables need, restartable, then the tables (``python -m wild_drive.tables``). The fast single-process path; a table
multirun (``python -m wild_drive.train --multirun +table=NAME seed=0,1,2``) runs the same pieces as parallel jobs.

Per seed: one encoder stage (``phase=encoders`` of :data:`~wild_drive.tables.spec.STAGE_EXPERIMENT`), each row's
experiment trained from it (``encoders_from``; a route-target variant's phase 2 from its base experiment's phase 1),
then each evaluation the tables name (:mod:`wild_drive.tables.protocol`, the layout and the rules both share). Each
piece composes the config ``python -m wild_drive.train`` / ``python -m wild_drive.eval`` would (same overrides) and
runs ``train_job`` / ``evaluate`` in this one process, so the imports and the BERTScore model are loaded once, not once
a piece. A finished piece is skipped, an interrupted training resumes (``ckpt_path=auto``), and a failed one leaves
``failed.json`` (``EVALUATION.failed.json``) and the suite goes on with the pieces that do not need it; running the
same command again retries it. ``RUNS/suite.jsonl`` records each invocation (command, git revision, seeds, overrides).
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from wild_drive.tables.protocol import Interrupted, Settings, git_revision, run_experiment
from wild_drive.tables.spec import EVALUATIONS, TABLES, jobs, table


def run_seed(
    data: Path,
    root: Path,
    seed: int,
    needed: dict[str, list[str]],
    *,
    train_overrides=(),
    eval_overrides=(),
    timings: Path,
    started: float | None = None,
) -> None:
    """Every piece of one seed that is not finished yet (:mod:`~wild_drive.tables.protocol`; those needing a failed one
    are left out): ``needed`` maps each experiment to its evaluations."""
    settings = Settings(
        data=data,
        timings=timings,
        train_overrides=tuple(train_overrides),
        eval_overrides=tuple(eval_overrides),
        started=time.time() if started is None else started,
    )
    for experiment, evaluations in needed.items():
        run_experiment(root, seed, experiment, evaluations, settings)


def run_suite(
    tables: list[str],
    *,
    runs: Path,
    data: Path,
    seeds: list[int],
    train_overrides=(),
    eval_overrides=(),
    evaluations: list[str] | None = None,
    experiments: list[str] | None = None,
    command: str | None = None,
) -> None:
    """Record the invocation in ``RUNS/suite.jsonl``, then run every seed's jobs (``experiments``: only those rows')."""
    needed = jobs([table(name) for name in tables], evaluations)
    if experiments is not None:
        unknown = sorted(set(experiments) - set(needed))
        if unknown:
            raise ValueError(f"--experiments {unknown}: not an experiment of {tables}; those are {sorted(needed)}")
        needed = {e: wanted for e, wanted in needed.items() if e in experiments}  # a variant's base trains on demand
    runs.mkdir(parents=True, exist_ok=True)
    invocation = {
        "command": command or shlex.join(["python", "-m", "wild_drive.tables.suite", *sys.argv[1:]]),
        "git": git_revision(),
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {platform.processor() or platform.platform()}",
        "tables": tables,
        "seeds": seeds,
        "data_dir": str(data),
        "train_overrides": list(train_overrides),
        "eval_overrides": list(eval_overrides),
        "evaluations": evaluations,
        "experiments": experiments,
    }
    with open(runs / "suite.jsonl", "a") as lines:
        lines.write(json.dumps(invocation) + "\n")
    started = time.time()
    for seed in seeds:
        run_seed(
            data,
            runs / f"seed{seed}",
            seed,
            needed,
            train_overrides=train_overrides,
            eval_overrides=eval_overrides,
            timings=runs / "timings.jsonl",
            started=started,
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wild_drive.tables.suite", description=__doc__.splitlines()[0])
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES))
    parser.add_argument("--data-dir", default="data", help="the folder holding orc2p/ (make demo's)")
    parser.add_argument("--runs", default="logs/tables")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", default="docs/tables", help="where the tables are written after the runs")
    parser.add_argument(
        "--evaluations",
        nargs="+",
        choices=list(EVALUATIONS),
        help="only these evaluations (default: every one the tables name)",
    )
    parser.add_argument(
        "--experiments", nargs="+", metavar="EXPERIMENT", help="only these rows' experiments (default: every one)"
    )
    parser.add_argument("--train", nargs="*", default=[], metavar="OVERRIDE", help="Hydra overrides of every training")
    parser.add_argument("--eval", nargs="*", default=[], metavar="OVERRIDE", help="Hydra overrides of every evaluation")
    args = parser.parse_args(argv)
    data, runs = Path(args.data_dir).resolve(), Path(args.runs).resolve()
    command = shlex.join(["python", "-m", "wild_drive.tables.suite", *(sys.argv[1:] if argv is None else argv)])
    try:
        run_suite(
            args.tables,
            runs=runs,
            data=data,
            seeds=args.seeds,
            train_overrides=args.train,
            eval_overrides=args.eval,
            evaluations=args.evaluations,
            experiments=args.experiments,
            command=command,
        )
    except Interrupted as stop:
        print(f"[suite] {stop}", file=sys.stderr)
        return 130
    from wild_drive.tables.__main__ import main as write_tables

    return write_tables(["--runs", str(runs), "--out", args.out, "--tables", *args.tables])


if __name__ == "__main__":
    sys.exit(main())
