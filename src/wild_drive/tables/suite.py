"""``python -m wild_drive.tables.suite --tables captioning planning ablation robustness --seeds 0 1 2``: every run the
tables need, restartable, then the tables (``python -m wild_drive.tables``).

Per seed: one encoder stage (``phase=encoders`` of :data:`~wild_drive.tables.spec.STAGE_EXPERIMENT`), each row's
experiment trained from it (``encoders_from``; a route-target variant's phase 2 from its base experiment's phase 1),
then each evaluation the tables name. Each job composes the config ``python -m wild_drive.train`` / ``python -m
wild_drive.eval`` would (same overrides) and runs ``train_job`` / ``evaluate`` in this one process, so the imports and
the BERTScore model are loaded once, not once a job. A finished job (its ``metrics.json`` / a readable
``EVALUATION.json``) is skipped, an interrupted training resumes (``ckpt_path=auto``), and a failed one leaves
``failed.json`` (``EVALUATION.failed.json``) and the suite goes on with the jobs that do not need it; running the same
command again retries it.

Layout: ``RUNS/seedN/encoders/``, ``RUNS/seedN/EXPERIMENT/train/`` (``train.log``),
``RUNS/seedN/EXPERIMENT/EVALUATION.json`` (and ``_predictions.jsonl``, ``eval_EVALUATION/eval.log``), ``RUNS/suite.jsonl`` (each invocation: command, git
revision, seeds, overrides), ``RUNS/timings.jsonl`` (each job's wall time).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import platform
import shlex
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path

from wild_drive.tables.spec import EVALUATIONS, STAGE_EXPERIMENT, TABLES, TRAINING, Training, jobs, table


class Interrupted(RuntimeError):
    """A job was stopped (Ctrl-C): the suite stops too, and the next run resumes it."""


def git_revision(start: Path | None = None) -> str:
    """``HEAD``'s commit of the checkout holding ``start`` (this package), ``+dirty`` with uncommitted changes."""
    where = str(start or Path(__file__).resolve().parent)
    try:
        head = subprocess.run(["git", "-C", where, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", where, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + ("+dirty" if dirty else "")


def parse_json_object(text: str) -> dict | None:
    """The JSON object ``text`` holds, or None where it holds none (cut short, another value: not trusted)."""
    try:
        value = json.loads(text)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, or None where it is missing or unreadable (half-written: not trusted)."""
    try:
        return parse_json_object(Path(path).read_text())
    except (OSError, UnicodeDecodeError):  # missing, unreadable, or bytes that are no text
        return None


def trained(run_dir: Path) -> bool:
    return read_json(Path(run_dir) / "metrics.json") is not None


def evaluated(output: Path) -> bool:
    report = read_json(output)
    return report is not None and "samples" in report


def compose(config_name: str, overrides: list[str]):
    """The ``conf/CONFIG_NAME.yaml`` config with Hydra ``overrides``, as ``python -m wild_drive.train`` / ``.eval`` would
    compose it (the job's folder given as ``paths.output_dir``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3", job_name=config_name):
        return hydra_compose(config_name, overrides=overrides)


def run_job(name: str, work: Callable[[], object], log_file: Path, failed_file: Path, timings: Path) -> bool:
    """Run one job in this process, its log records also to ``log_file``; True when it succeeded. An exception is
    written to ``failed_file`` (unless the job wrote it itself, as ``train_job`` does) and the suite goes on; Ctrl-C
    raises :class:`Interrupted`."""
    failed_file.unlink(missing_ok=True)  # a retry: the old failure is not this run's
    log_file.parent.mkdir(parents=True, exist_ok=True)
    root = logging.getLogger()
    handler, level = logging.FileHandler(log_file), root.level
    handler.setFormatter(logging.Formatter("[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"))
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    start, code = time.perf_counter(), 0
    try:
        work()
    except KeyboardInterrupt as stop:
        code = 130
        raise Interrupted(f"{name} interrupted; run the same command again to resume it") from stop
    except Exception as error:  # noqa: BLE001  (any failure of a job is recorded, the suite goes on)
        code = 1
        if read_json(failed_file) is None:
            failed_file.parent.mkdir(parents=True, exist_ok=True)
            failed_file.write_text(json.dumps({"error": f"{type(error).__name__}: {error}",
                                               "traceback": traceback.format_exc()}, indent=2))
    finally:
        seconds = time.perf_counter() - start
        root.removeHandler(handler)
        handler.close()
        root.setLevel(level)
        with open(timings, "a") as lines:
            lines.write(json.dumps({"job": name, "seconds": round(seconds, 1), "ok": code == 0}) + "\n")
        gc.collect()
    if code == 0:
        print(f"[suite] {name}: done in {seconds:.0f} s", flush=True)
        return True
    error = str(read_json(failed_file).get("error", "failed")).splitlines()[0]
    print(f"[suite] {name}: FAILED after {seconds:.0f} s ({error}); details in {failed_file}", flush=True)
    return False


def train_run(overrides: list[str]) -> Callable[[], object]:
    def work():
        from wild_drive.training.run import train_job

        return train_job(compose("train", overrides))

    return work


def eval_run(overrides: list[str]) -> Callable[[], object]:
    def work():
        from wild_drive.training.evaluate import evaluate

        return evaluate(compose("eval", overrides))

    return work


# every training's first overrides (an experiment's or the command's own come after): CSV logs, not a W&B run per job
SUITE_TRAIN_DEFAULTS = ("logger=csv",)


def run_seed(data: Path, root: Path, seed: int, needed: dict[str, list[str]], *, train_overrides=(),
             eval_overrides=(), timings: Path, stage_experiment: str = STAGE_EXPERIMENT,
             training: dict[str, Training] = TRAINING) -> None:
    """Every job of one seed that is not finished yet (those needing a failed one are left out): ``needed`` maps each
    experiment to its evaluations, ``training`` says which start from another's phase 1."""
    from wild_drive.demo import final_checkpoint
    from wild_drive.training.run import finished_phase

    common = [*SUITE_TRAIN_DEFAULTS, f"paths.data_dir={data}", f"seed={seed}", "test=false", "ckpt_path=auto",
              *train_overrides]
    stage = root / "encoders"
    if not trained(stage):
        ok = run_job(f"seed {seed} encoder stage",
                     train_run([f"+experiment={stage_experiment}", *common, "phase=encoders", f"paths.output_dir={stage}"]),
                     stage / "train.log", stage / "failed.json", timings)
        if not ok:
            return
    stage_checkpoint = stage / "phase1" / "checkpoints" / "last.ckpt"
    for experiment, evaluations in needed.items():
        train_dir = root / experiment / "train"
        if not trained(train_dir):
            after = training.get(experiment)
            if after is not None and after.after:
                base = finished_phase(root / after.after / "train" / "phase1")
                if base is None:  # its base failed: the collector reports this row as failed with it
                    continue
                start = [f"init_from='{base['best']}'"]
            else:
                start = [f"encoders_from='{stage_checkpoint}'"]
            ok = run_job(f"seed {seed} {experiment} training",
                         train_run([f"+experiment={experiment}", *common, *start, f"paths.output_dir={train_dir}"]),
                         train_dir / "train.log", train_dir / "failed.json", timings)
            if not ok:
                continue
        best = final_checkpoint(train_dir)
        for name in evaluations:
            output = root / experiment / f"{name}.json"
            if evaluated(output):
                continue
            folder = root / experiment / f"eval_{name}"
            run_job(f"seed {seed} {experiment} {name}",
                    eval_run([f"ckpt='{best}'", f"paths.data_dir={data}", f"seed={seed}", "split=testing",
                              *EVALUATIONS[name], *eval_overrides, f"paths.output_dir={folder}", f"output_file={output}",
                              f"predictions_file={root / experiment / (name + '_predictions.jsonl')}"]),
                    folder / "eval.log", root / experiment / f"{name}.failed.json", timings)


def run_suite(tables: list[str], *, runs: Path, data: Path, seeds: list[int], train_overrides=(), eval_overrides=(),
              evaluations: list[str] | None = None, command: str | None = None) -> None:
    """Record the invocation in ``RUNS/suite.jsonl``, then run every seed's jobs."""
    runs.mkdir(parents=True, exist_ok=True)
    needed = jobs([table(name) for name in tables], evaluations)
    invocation = {"command": command or shlex.join(["python", "-m", "wild_drive.tables.suite", *sys.argv[1:]]),
                  "git": git_revision(), "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                  "machine": f"{platform.machine()}, {platform.processor() or platform.platform()}",
                  "tables": tables, "seeds": seeds, "data_dir": str(data), "train_overrides": list(train_overrides),
                  "eval_overrides": list(eval_overrides), "evaluations": evaluations}
    with open(runs / "suite.jsonl", "a") as lines:
        lines.write(json.dumps(invocation) + "\n")
    for seed in seeds:
        run_seed(data, runs / f"seed{seed}", seed, needed, train_overrides=train_overrides,
                 eval_overrides=eval_overrides, timings=runs / "timings.jsonl")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wild_drive.tables.suite", description=__doc__.splitlines()[0])
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES))
    parser.add_argument("--data-dir", default="data", help="the folder holding orc2p/ (make demo's)")
    parser.add_argument("--runs", default="logs/tables")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", default="docs/tables", help="where the tables are written after the runs")
    parser.add_argument("--evaluations", nargs="+", choices=list(EVALUATIONS),
                        help="only these evaluations (default: every one the tables name)")
    parser.add_argument("--train", nargs="*", default=[], metavar="OVERRIDE", help="Hydra overrides of every training")
    parser.add_argument("--eval", nargs="*", default=[], metavar="OVERRIDE", help="Hydra overrides of every evaluation")
    args = parser.parse_args(argv)
    data, runs = Path(args.data_dir).resolve(), Path(args.runs).resolve()
    command = shlex.join(["python", "-m", "wild_drive.tables.suite", *(sys.argv[1:] if argv is None else argv)])
    try:
        run_suite(args.tables, runs=runs, data=data, seeds=args.seeds, train_overrides=args.train,
                  eval_overrides=args.eval, evaluations=args.evaluations, command=command)
    except Interrupted as stop:
        print(f"[suite] {stop}", file=sys.stderr)
        return 130
    from wild_drive.tables.__main__ import main as write_tables

    return write_tables(["--runs", str(runs), "--out", args.out, "--tables", *args.tables])


if __name__ == "__main__":
    sys.exit(main())
