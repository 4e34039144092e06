"""``python -m wild_drive.train +experiment=NAME [overrides]``: train (both phases by default).
``python -m wild_drive.train --multirun +table=NAME seed=0,1,2``: a table's rows, one job per experiment and seed
(:mod:`wild_drive.tables.multirun`).

Heavy imports happen inside ``main`` so ``--help`` and ``--cfg job`` answer in a second or two.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from wild_drive.config import config_dir
from wild_drive.tables.multirun import register_resolver

register_resolver()  # conf/table/*.yaml sweep over their rows' experiments


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="train")
def main(cfg: DictConfig) -> float | None:
    from wild_drive.data.embedded import prepare_embedded_data
    from wild_drive.training.run import train_job

    if cfg.get("table") is not None:  # a job of a table multirun: its row's pieces
        from wild_drive.tables.multirun import table_job

        table_job(cfg)
        return None
    prepare_embedded_data(cfg)  # the embedded default's synthetic benchmark, where it is missing (never real data)
    metrics = train_job(cfg)
    # A sweeper optimising a metric reads the return value.
    return metrics.get(cfg.get("optimized_metric")) if cfg.get("optimized_metric") else None


if __name__ == "__main__":
    main()
