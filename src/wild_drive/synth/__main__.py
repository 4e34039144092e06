"""``python -m wild_drive.synth preset=mini out_dir=DIR seed=0``: write a synthetic ORAD-3D world."""

from __future__ import annotations

import hydra

from wild_drive.config import config_dir


@hydra.main(version_base="1.3", config_path=config_dir(), config_name="synth")
def main(cfg) -> None:
    import time

    from wild_drive.synth import generate

    start = time.perf_counter()
    root = generate(cfg, cfg.out_dir, int(cfg.seed))
    print(f"wrote {root} in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
