"""The tables' runs, one experiment of one seed at a time: the job list that the suite (one process) and a table
multirun job (:mod:`wild_drive.tables.multirun`, any Hydra launcher) both run.

Layout of a runs folder ``RUNS``: ``RUNS/seedN/encoders/`` (the seed's encoder stage), ``RUNS/seedN/EXPERIMENT/train/``
(``train.log``), ``RUNS/seedN/EXPERIMENT/EVALUATION.json`` (and ``_predictions.jsonl``, ``eval_EVALUATION/eval.log``),
``RUNS/timings.jsonl`` (each piece's wall time).

A piece (the stage, a training, an evaluation) is made under an exclusive lock on ``PIECE.lock`` beside it, by the first
job that needs it. A job that needs a piece another one is making waits, then finds it finished and reuses it: a stage
or a training is finished once its ``metrics.json`` exists and an evaluation once its report does, both written last,
so nothing is read half-written and nothing is trained twice. A killed job's lock goes with its process, and the next
job that needs the piece resumes it (``ckpt_path=auto``: the run folder's fingerprint must be the same run's). A piece
that failed (``failed.json``, ``EVALUATION.failed.json``) since this run started (``Settings.started``) is not tried
again by the jobs that need it; the next run retries it.
"""

from __future__ import annotations

import fcntl
import gc
import json
import logging
import subprocess
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from wild_drive.tables.spec import EVALUATIONS, STAGE_EXPERIMENT, TRAINING, Training

log = logging.getLogger(__name__)

# every training's first overrides (an experiment's or the command's own come after): CSV logs, not a W&B run per job
TRAIN_DEFAULTS = ("logger=csv",)


class Interrupted(RuntimeError):
    """A job was stopped (Ctrl-C): the run stops too, and the next run resumes it."""


@dataclass(frozen=True)
class Settings:
    """What every piece of a run shares: the data folder (holding ``orc2p/``), the Hydra overrides of every training
    and every evaluation, where the timings go, and when the run started (a piece failed since then is not retried)."""

    data: Path
    timings: Path
    train_overrides: tuple[str, ...] = ()
    eval_overrides: tuple[str, ...] = ()
    started: float = field(default_factory=time.time)
    stage_experiment: str = STAGE_EXPERIMENT
    training: dict[str, Training] = field(default_factory=lambda: dict(TRAINING))


def git_revision(start: Path | None = None) -> str:
    """``HEAD``'s commit of the checkout holding ``start`` (this package), ``+dirty`` with uncommitted changes."""
    where = str(start or Path(__file__).resolve().parent)
    try:
        head = subprocess.run(
            ["git", "-C", where, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", where, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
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
    compose it (the job's folder given as ``paths.output_dir``); inside a Hydra job, with that job's config loader."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from wild_drive.config import config_dir

    if GlobalHydra.instance().is_initialized():  # a multirun job: the app's own search path
        return hydra_compose(config_name, overrides=overrides)
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3", job_name=config_name):
        return hydra_compose(config_name, overrides=overrides)


@contextmanager
def locked(target: Path) -> Iterator[None]:
    """Hold the exclusive lock of ``target`` (a file ``TARGET.lock`` beside it; ``flock``, released when the process
    ends however it ends), waiting while another process holds it."""
    path = target.with_name(target.name + ".lock")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"[tables] waiting for {target} (another job is making it)", flush=True)
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def run_job(name: str, work: Callable[[], object], log_file: Path, failed_file: Path, timings: Path) -> bool:
    """Run one piece in this process, its log records also to ``log_file``; True when it succeeded. An exception is
    written to ``failed_file`` (unless the piece wrote it itself, as ``train_job`` does) and the run goes on; Ctrl-C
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
    except Exception as error:  # noqa: BLE001  (any failure of a piece is recorded, the run goes on)
        code = 1
        if read_json(failed_file) is None:
            failed_file.parent.mkdir(parents=True, exist_ok=True)
            failed_file.write_text(
                json.dumps({"error": f"{type(error).__name__}: {error}", "traceback": traceback.format_exc()}, indent=2)
            )
    finally:
        seconds = time.perf_counter() - start
        root.removeHandler(handler)
        handler.close()
        root.setLevel(level)
        with open(timings, "a") as lines:  # one short line, appended: parallel jobs do not mix their lines
            lines.write(json.dumps({"job": name, "seconds": round(seconds, 1), "ok": code == 0}) + "\n")
        gc.collect()
    if code == 0:
        print(f"[tables] {name}: done in {seconds:.0f} s", flush=True)
        return True
    error = str(read_json(failed_file).get("error", "failed")).splitlines()[0]
    print(f"[tables] {name}: FAILED after {seconds:.0f} s ({error}); details in {failed_file}", flush=True)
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


def _failed_since(failed_file: Path, started: float) -> bool:
    return failed_file.is_file() and failed_file.stat().st_mtime >= started


def _piece(
    name: str,
    target: Path,
    done: Callable[[], bool],
    work: Callable[[], object],
    log_file: Path,
    failed_file: Path,
    settings: Settings,
) -> bool:
    """Make one piece under its lock, unless it is finished or failed since the run started; True when finished."""
    with locked(target):
        if done():
            return True
        if _failed_since(failed_file, settings.started):
            return False
        return run_job(name, work, log_file, failed_file, settings.timings)


def stage_checkpoint(root: Path) -> Path:
    return root / "encoders" / "phase1" / "checkpoints" / "last.ckpt"


def _train_common(seed: int, settings: Settings) -> list[str]:
    return [
        *TRAIN_DEFAULTS,
        f"paths.data_dir={settings.data}",
        f"seed={seed}",
        "test=false",
        "ckpt_path=auto",
        *settings.train_overrides,
    ]


def ensure_stage(root: Path, seed: int, settings: Settings) -> bool:
    """The seed's encoder stage (``phase=encoders`` of the stage experiment) in ``root/encoders``."""
    stage = root / "encoders"
    overrides = [
        f"+experiment={settings.stage_experiment}",
        *_train_common(seed, settings),
        "phase=encoders",
        f"paths.output_dir={stage}",
    ]
    return _piece(
        f"seed {seed} encoder stage",
        stage,
        lambda: trained(stage),
        train_run(overrides),
        stage / "train.log",
        stage / "failed.json",
        settings,
    )


def ensure_training(root: Path, seed: int, experiment: str, settings: Settings) -> bool:
    """``experiment`` trained in ``root/EXPERIMENT/train``: from the seed's encoder stage (``encoders_from``), or for a
    variant (``Training.after``) phase 2 alone from its base experiment's phase 1, each made first where needed."""
    from wild_drive.training.run import finished_phase

    after = settings.training.get(experiment)
    if after is not None and after.after:
        if not ensure_training(root, seed, after.after, settings):
            return False
        base = finished_phase(root / after.after / "train" / "phase1")
        if base is None:
            raise FileNotFoundError(
                f"{root / after.after / 'train'}: trained, but no phase1/done.json to start {experiment} from"
            )
        start = [f"init_from='{base['best']}'"]
    else:
        if not ensure_stage(root, seed, settings):
            return False
        start = [f"encoders_from='{stage_checkpoint(root)}'"]
    train_dir = root / experiment / "train"
    overrides = [f"+experiment={experiment}", *_train_common(seed, settings), *start, f"paths.output_dir={train_dir}"]
    return _piece(
        f"seed {seed} {experiment} training",
        train_dir,
        lambda: trained(train_dir),
        train_run(overrides),
        train_dir / "train.log",
        train_dir / "failed.json",
        settings,
    )


def ensure_evaluation(root: Path, seed: int, experiment: str, name: str, settings: Settings) -> bool:
    """Evaluation ``name`` (:data:`~wild_drive.tables.spec.EVALUATIONS`) of the trained ``experiment`` in
    ``root/EXPERIMENT/NAME.json``."""
    from wild_drive.demo import final_checkpoint

    folder, output = root / experiment, root / experiment / f"{name}.json"

    def work():  # the checkpoint is read when the piece runs, after its training
        return eval_run(
            [
                f"ckpt='{final_checkpoint(folder / 'train')}'",
                f"paths.data_dir={settings.data}",
                f"seed={seed}",
                "split=testing",
                *EVALUATIONS[name],
                *settings.eval_overrides,
                f"paths.output_dir={folder / f'eval_{name}'}",
                f"output_file={output}",
                f"predictions_file={folder / (name + '_predictions.jsonl')}",
            ]
        )()

    return _piece(
        f"seed {seed} {experiment} {name}",
        output,
        lambda: evaluated(output),
        work,
        folder / f"eval_{name}" / "eval.log",
        folder / f"{name}.failed.json",
        settings,
    )


def run_experiment(root: Path, seed: int, experiment: str, evaluations: list[str], settings: Settings) -> list[str]:
    """One row experiment of one seed (``root``: ``RUNS/seedN``): its training and each of ``evaluations``, with what
    they need first. Returns the pieces that did not finish (empty: all did)."""
    if not ensure_training(root, seed, experiment, settings):
        return [f"seed {seed} {experiment} training (or what it starts from)"]
    return [
        f"seed {seed} {experiment} {name}"
        for name in evaluations
        if not ensure_evaluation(root, seed, experiment, name, settings)
    ]
