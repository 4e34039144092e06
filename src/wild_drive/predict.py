"""``python -m wild_drive.predict ckpt=PATH input=testing|SEQUENCE_DIR|FRAME_FILE [limit=N] [out_dir=DIR]``: per frame
the caption (text and slots), the trajectory with mode scores, the routing per task, seconds per stage and a figure."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from wild_drive.config import config_dir


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="predict")
def main(cfg: DictConfig) -> None:
    from wild_drive.inference.predict_run import run_predict
    from wild_drive.training.run import quiet_duplicate_logging

    quiet_duplicate_logging()
    run_predict(cfg)


if __name__ == "__main__":
    main()
