"""``python -m wild_drive.build root=DIR out_dir=DIR [poses=kiss_icp|file|auto] [keyframe_stride=N] [build.workers=N]``.

Reads an ORAD-3D root (real or synthetic) and writes OR-C2P: ``<out_dir>/<split>.jsonl``,
``metadata.json``, ``trajectory_set.npy`` (CoverNet) and ``anchors.npy`` (MultiPath). Configuration: ``conf/build.yaml``. Heavy imports
happen inside ``main`` so ``--help`` stays fast.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from wild_drive.config import config_dir


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="build")
def main(cfg: DictConfig) -> None:
    from wild_drive.build.pipeline import build_benchmark
    from wild_drive.plugins import discover

    discover(cfg.paths.get("plugins_dir"))
    options = OmegaConf.to_container(cfg.build, resolve=True)
    meta = build_benchmark(cfg.root, cfg.out_dir, overwrite=bool(cfg.overwrite), **options)
    if meta.get("kept"):  # up to date: nothing was built
        return
    counts = ", ".join(f"{split} {c['samples']}" for split, c in meta["counts"].items())
    timing = meta["timing"]
    print(
        f"OR-C2P written to {cfg.out_dir}: {counts} samples; {meta['frames_read']} frames in {timing['total_s']} s "
        f"({timing['frames_per_s']} frames/s over the {timing['frames_built']} built by {timing['workers']} worker(s), "
        f"odometry {timing['odometry_s']} s)"
    )
    if meta["ate"]:
        rmse = [a["ate_rmse_m"] for a in meta["ate"].values()]
        print(
            f"pose error against poses.txt: ATE RMSE mean {sum(rmse) / len(rmse):.3f} m, max {max(rmse):.3f} m "
            f"over {len(rmse)} sequences"
        )
    print(
        f"skipped {meta['skipped_total']} frame(s)"
        + (
            ""
            if not meta["skipped"]
            else ": "
            + "; ".join(f"{n} x {reason}" for reason, n in sorted(meta["skipped"].items(), key=lambda kv: -kv[1]))
        )
    )


if __name__ == "__main__":
    main()
