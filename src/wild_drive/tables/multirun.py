"""A table as a Hydra multirun: ``python -m wild_drive.train --multirun +table=NAME seed=0,1,2``.

``conf/table/NAME.yaml`` sweeps ``+experiment`` over the table's row experiments (:func:`table_experiments`, from
:mod:`wild_drive.tables.spec`; ``+table=all``: every table's, the suite), so each job is one experiment of one seed,
with any launcher. A job (:func:`table_job`) runs that experiment's pieces of the protocol
(:mod:`wild_drive.tables.protocol`) in the sweep folder, in the suite's layout: the seed's encoder stage and a variant's
base made by the first job that needs them, the experiment's training, then its evaluations. Its own Hydra folder keeps
``.hydra/`` (what the collector reads) and its log. Heavy imports happen inside the functions: the resolver runs
whenever the train app composes a config.
"""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

RESOLVER = "table_experiments"
ALL = "all"  # +table=all: every table (the suite's default)
# the job's own overrides that are not the trainings': the table, the swept experiment, what the protocol sets itself
OWN_KEYS = ("table", "experiment", "seed", "paths.data_dir", "paths.output_dir", "ckpt_path", "test")


def needed(name: str, evaluations=None) -> dict[str, list[str]]:
    """Experiment -> its evaluations for table ``name`` (``all``: every table), those in ``evaluations`` (None: all)."""
    from wild_drive.tables.spec import TABLES, jobs, table

    tables = list(TABLES.values()) if name == ALL else [table(str(name))]
    return jobs(tables, list(evaluations) if evaluations is not None else None)


def table_experiments(name: str, evaluations=None) -> str:
    """The sweep over table ``name``'s experiments (``a,b,c``, a variant's base included), those with a row in
    ``evaluations`` (None: every evaluation)."""
    return ",".join(needed(str(name), evaluations))


def register_resolver() -> None:
    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, table_experiments)


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def training_overrides(task_overrides: list[str]) -> list[str]:
    """The job's command-line overrides that go to every training it runs (the table's and the protocol's own left
    out)."""
    return [o for o in task_overrides if not any(_key(o) == k or _key(o).startswith(f"{k}.") for k in OWN_KEYS)]


def sweep_started(runs: Path) -> float:
    """When the sweep started (its ``multirun.yaml``, written first), else now: a piece failed since then is not
    retried by this sweep's other jobs."""
    marker = Path(runs) / "multirun.yaml"
    return marker.stat().st_mtime if marker.is_file() else time.time()


def table_job(cfg: DictConfig) -> list[str]:
    """One job of a table multirun: the pieces of ``+experiment=...``'s row for ``seed``; raises naming the pieces that
    failed (each leaves its ``failed.json``), so that Hydra's launcher reports the job as failed."""
    from hydra.core.hydra_config import HydraConfig

    from wild_drive.data.embedded import prepare_embedded_data
    from wild_drive.tables.protocol import Settings, locked, run_experiment

    hydra = HydraConfig.get()
    experiment = hydra.runtime.choices.get("experiment")
    name = str(cfg.table.name)
    evaluations = OmegaConf.to_container(cfg.table.evaluations) if cfg.table.get("evaluations") is not None else None
    pieces = needed(name, evaluations)
    if experiment is None:
        raise ValueError(
            f"+table={name} is a multirun (python -m wild_drive.train --multirun +table={name} seed=0): "
            "each of its jobs gets a row's +experiment=..."
        )
    if experiment not in pieces:
        raise ValueError(
            f"+table={name}: +experiment={experiment} is not one of its rows' experiments ({', '.join(pieces)})"
        )
    runs, seed = Path(str(hydra.sweep.dir)).resolve(), int(cfg.seed)
    runs.mkdir(parents=True, exist_ok=True)
    with locked(runs / "data"):  # a fresh checkout: the first job builds the embedded benchmark, the others wait
        prepare_embedded_data(cfg)
    settings = Settings(
        data=Path(str(cfg.paths.data_dir)).resolve(),
        timings=runs / "timings.jsonl",
        train_overrides=tuple(training_overrides(list(hydra.overrides.task))),
        eval_overrides=tuple(str(o) for o in cfg.table.eval_overrides),
        started=sweep_started(runs),
    )
    failed = run_experiment(runs / f"seed{seed}", seed, experiment, pieces[experiment], settings)
    if failed:
        raise RuntimeError(
            f"{'; '.join(failed)} did not finish (failed.json in {runs / f'seed{seed}'}); run the same "
            "command again to retry"
        )
    return [f"seed {seed} {experiment} {e}" for e in pieces[experiment]]
