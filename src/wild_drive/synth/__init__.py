"""A synthetic off-road world written in the ORAD-3D layout (plus ground-truth ``labels/``).

    from wild_drive.synth import make_world
    root = make_world(tmp_path, preset="tiny", seed=0)   # training/ validation/ testing/

CLI (Hydra): ``python -m wild_drive.synth preset=mini out_dir=DIR seed=0``. Modules: terrain,
materials, obstacles, motion, weather, rig, raycast, camera, lidar, labels, scene_text, world,
writer, presets. Importing this package is cheap (numpy / scipy load in the functions).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

SPLIT_TAGS = {"training": "tr", "validation": "va", "testing": "te"}


def sequence_specs(cfg, seed: int) -> list:
    """The sequences of a world: split, name, condition, seed and start time, all from ``seed``."""
    import numpy as np

    from .weather import assign_conditions
    from .world import SequenceSpec

    specs = []
    root_rng = np.random.default_rng(seed)
    start = 1_600_000_000_000 + int(root_rng.integers(0, 10**10))
    for split_idx, split in enumerate(("training", "validation", "testing")):
        n = int(cfg.splits.get(split, 0))
        conditions = assign_conditions(n, np.random.default_rng([seed, split_idx]))
        for i, (weather, illum) in enumerate(conditions):
            seq_seed = int(np.random.SeedSequence([seed, split_idx, i]).generate_state(1)[0])
            specs.append(
                SequenceSpec(
                    split=split,
                    name=f"syn{seed:03d}_{SPLIT_TAGS[split]}{i:03d}",
                    index=i,
                    weather=weather,
                    illumination=illum,
                    seed=seq_seed,
                    start_ms=start,
                )
            )
            start += 3_600_000 + int(root_rng.integers(0, 600_000))
    return specs


def _job(args):
    from .writer import write_sequence

    spec, world, root = args
    return write_sequence(spec, world, root)


def world_fingerprint(cfg, seed: int) -> dict:
    """What makes a world (:mod:`wild_drive.fingerprint`): the seed, the splits, the ``world`` options, the labels'
    format and the code revision; not where it is written, the progress bar or the worker count."""
    from omegaconf import OmegaConf

    from wild_drive import fingerprint

    from .labels import LABELS_FORMAT

    return fingerprint.make(
        "synth",
        {
            "seed": int(seed),
            "splits": OmegaConf.to_container(cfg.splits, resolve=True),
            "world": OmegaConf.to_container(cfg.world, resolve=True),
            "labels_format": LABELS_FORMAT,
        },
    )


def _clean_world(root: Path) -> None:
    """Remove what ``generate`` writes (the split folders, world.json, the fingerprint), world.json first."""
    import shutil

    from wild_drive.fingerprint import FILE

    (root / "world.json").unlink(missing_ok=True)
    for split in SPLIT_TAGS:
        shutil.rmtree(root / split, ignore_errors=True)
    (root / FILE).unlink(missing_ok=True)


def generate(cfg, out_dir: Path | str, seed: int) -> Path:
    """Write the world described by a resolved config (see ``presets.load_config``).

    ``out_dir`` must be empty, absent or a world of the same fingerprint (an interrupted one is written again, a
    complete one, with its ``world.json``, is kept); another world there is refused with the difference, or replaced
    with ``overwrite=true``."""
    from omegaconf import OmegaConf

    from wild_drive import fingerprint

    from .writer import write_sequence

    root = Path(out_dir)
    reuse = fingerprint.claim(
        root,
        world_fingerprint(cfg, seed),
        what="a synthetic world",
        overwrite=bool(cfg.get("overwrite", False)),
        clean=_clean_world,
        owned=lambda p: p.name in (*SPLIT_TAGS, "world.json", ".complete"),
    )
    if reuse and (root / "world.json").is_file():
        return root  # complete, and what this config would write
    specs = sequence_specs(cfg, seed)
    world = cfg.world
    n_frames = sum(int(round(world.duration_s * world.rate_hz / world.frame_stride)) for _ in specs)
    bar = None
    if cfg.get("progress", False):
        from tqdm import tqdm

        bar = tqdm(total=n_frames, desc="synth", unit="frame")
    stats = []
    if int(cfg.workers) > 1 and len(specs) > 1:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        with ctx.Pool(int(cfg.workers)) as pool:
            for result in pool.imap_unordered(_job, [(s, world, root) for s in specs]):
                stats.append(result)
                if bar is not None:
                    bar.update(result["frames"])
    else:
        for spec in specs:
            stats.append(write_sequence(spec, world, root, progress=bar.update if bar is not None else None))
    if bar is not None:
        bar.close()
    from .labels import LABELS_FORMAT

    meta = {
        "seed": seed,
        "labels_format": LABELS_FORMAT,
        "config": OmegaConf.to_container(cfg, resolve=True),
        "sequences": [{**vars(s), **next(x for x in stats if x["sequence"] == f"{s.split}/{s.name}")} for s in specs],
    }
    from wild_drive.atomic import write_json

    write_json(root / "world.json", meta, indent=1)  # last: its presence marks the world complete
    return root


def make_world(out_dir: Path | str, preset: str = "tiny", seed: int = 0, **overrides: Any) -> Path:
    """Write a synthetic world under ``out_dir`` and return its root (holding the split folders).

    ``overrides`` set world options (``duration_s=2.0``, ``lidar={"azimuth_res_deg": 2.0}``) or
    top-level ones (``splits={...}``, ``workers=2``, ``progress=True``).
    """
    from .presets import load_config

    overrides.setdefault("progress", False)
    return generate(load_config(preset, **overrides), out_dir, seed)


__all__ = ["make_world", "generate", "sequence_specs"]
