"""``python -m wild_drive.eval ckpt=PATH [split=testing] [corruption=NAME severity=3]``: metrics JSON."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from wild_drive.config import config_dir


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="eval")
def main(cfg: DictConfig) -> None:
    from wild_drive.training.evaluate import evaluate

    evaluate(cfg)


if __name__ == "__main__":
    main()
