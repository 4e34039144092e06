"""``python -m wild_drive.bench [sizes=[tiny,0_5b]] [repeats=2] [threads=N]``: seconds per sample by stage for every
decoding variant (HF generate, greedy, structured, speculative), with and without int8, on random weights."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from wild_drive.config import config_dir


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="bench")
def main(cfg: DictConfig) -> None:
    from wild_drive.inference.bench import run_bench

    run_bench(cfg)


if __name__ == "__main__":
    main()
