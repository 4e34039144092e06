"""A training run folder's fingerprint and the rules for reusing it (``train`` checks them before anything runs).

- a new (absent or empty) folder gets ``fingerprint.json``: the resolved config that shapes the run (components,
  data options, phases, trainer, seed, checkpointing; not paths, loggers, other callbacks), the code revision, and the digests of its
  inputs (the benchmark's fingerprint, ``encoders_from`` / ``init_from`` files);
- a folder with another fingerprint is refused with the keys that differ (another seed, experiment, dataset ...);
- ``ckpt_path=last`` resumes only a folder that holds this run's fingerprint, else it is an error naming the folder
  (a mistyped ``hydra.run.dir`` would otherwise start from scratch);
- ``ckpt_path=auto`` resumes this run's folder, or starts the run in a new one (the demo's and resume drills' one
  command);
- without ``ckpt_path``, a folder where this run already wrote a checkpoint or a ``done.json`` is refused (it would
  overwrite ``last.ckpt`` while a later resume trusted the older ``done.json``), with how to resume or start over.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from wild_drive import fingerprint
from wild_drive.fingerprint import StaleOutputError


class RunFolderError(StaleOutputError):
    """``hydra.run.dir`` is not a folder this run may write: another run's, or none to resume."""


# top-level keys that do not change what a run computes
IGNORED = (
    "paths",
    "logger",
    "ckpt_path",
    "test",
    "task_name",
    "hydra",
    "optimized_metric",
    "encoders_from",
    "init_from",
    "build_if_missing",
)
IGNORED_DATA = ("manifest_dir", "num_workers", "cache_frames")


def run_fingerprint(cfg: DictConfig) -> dict[str, Any]:
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.paths.output_dir = "RUN"  # where the folder is does not matter (a moved folder resumes)
    config = OmegaConf.to_container(cfg, resolve=True)
    for key in IGNORED:
        config.pop(key, None)
    for key in IGNORED_DATA:
        config.get("data", {}).pop(key, None)
    # of the callbacks only the checkpointing shapes the run (a progress bar, an InterruptAtEpoch drill do not)
    config["callbacks"] = {k: v for k, v in (config.get("callbacks") or {}).items() if k == "model_checkpoint"}
    inputs = {
        "manifests": fingerprint.input_digest(cfg.data.manifest_dir),
        "encoders_from": fingerprint.input_digest(cfg.get("encoders_from")),
        "init_from": fingerprint.input_digest(cfg.get("init_from")),
    }
    return fingerprint.make("train", config, inputs)


def started(out_dir: Path) -> list[Path]:
    """What a run left in ``out_dir``: its phases' ``done.json`` and ``last.ckpt``."""
    return sorted([*out_dir.glob("phase*/done.json"), *out_dir.glob("phase*/checkpoints/last.ckpt")])


def claim_run_folder(cfg: DictConfig, out_dir: Path) -> None:
    """Check ``out_dir`` against the run ``cfg`` describes (module docstring) and write its fingerprint if new."""
    out_dir = Path(out_dir)
    wanted = run_fingerprint(cfg)
    have = fingerprint.read(out_dir)
    left = started(out_dir)
    resume = cfg.get("ckpt_path") == "last"  # "auto" starts a run where there is none
    start_over = f"delete {out_dir} to start over, or pass another hydra.run.dir"
    if have is None:
        if left:
            raise RunFolderError(
                f"{out_dir} holds a run ({left[0].relative_to(out_dir)}) but no "
                f"{fingerprint.FILE} (an older version's run): {start_over}"
            )
        if resume:
            raise RunFolderError(
                f"ckpt_path=last but {out_dir} holds no run to resume (no {fingerprint.FILE}, no "
                "phase*/checkpoints/last.ckpt): check hydra.run.dir, or drop ckpt_path=last to "
                "start a new run there"
            )
        out_dir.mkdir(parents=True, exist_ok=True)
        fingerprint.write(out_dir, wanted)
        return
    if have != wanted:
        diff = "; ".join(fingerprint.differences(have, wanted))
        raise RunFolderError(f"{out_dir} holds a run of another configuration ({diff}): {start_over}")
    if left and cfg.get("ckpt_path") in (None, ""):
        raise RunFolderError(
            f"{out_dir} already holds this run ({', '.join(str(p.relative_to(out_dir)) for p in left[:3])}): "
            f"pass ckpt_path=last to resume it, or {start_over}"
        )
