"""``python -m wild_drive.figures`` (``make figures``): the docs' prediction pictures redrawn from a checkpoint.

Each picture of :data:`FIGURES` is one frame that ``python -m wild_drive.predict`` draws (its real command line,
printed before it runs), copied into ``--out`` under the picture's name. ``--ckpt`` is a checkpoint file or a training
run's folder, whose final checkpoint is taken (:func:`wild_drive.demo.final_checkpoint`); the default is the demo's
run, so ``make demo`` then ``make figures`` redraws the README's picture from what the demo trained.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from wild_drive.demo import final_checkpoint

# picture file -> the predict overrides that draw it (one frame of the OR-C2P test split of the demo's world)
FIGURES: dict[str, tuple[str, ...]] = {
    "predict_syn000_te000.png": ("input=testing", "sequence=syn000_te000", "limit=1"),
}


def checkpoint_file(ckpt: Path) -> Path:
    """``ckpt`` itself when it is a file, the final checkpoint of the training run in it when it is a folder."""
    if ckpt.is_dir():
        ckpt = Path(final_checkpoint(ckpt))  # FileNotFoundError: the run finished no phase
    if not ckpt.is_file():
        raise FileNotFoundError(f"{ckpt}: no such checkpoint")
    return ckpt


def draw_figure(name: str, ckpt: Path, data_dir: Path, out: Path) -> Path:
    """Predict the frame of ``FIGURES[name]`` with ``ckpt`` and copy its figure to ``out / name``."""
    with tempfile.TemporaryDirectory(prefix="wild-drive-figure-") as work:
        args = [
            sys.executable,
            "-m",
            "wild_drive.predict",
            f"ckpt='{ckpt}'",
            f"paths.data_dir='{data_dir}'",
            *FIGURES[name],
            "gif=false",
            f"hydra.run.dir='{work}'",
        ]
        print(f"\n$ {shlex.join(['python', *args[1:]])}", flush=True)
        subprocess.run(args, check=True)
        drawn = sorted(Path(work).glob("*.png"))
        if len(drawn) != 1:
            raise RuntimeError(f"predict {' '.join(FIGURES[name])} drew {len(drawn)} figures, not one")
        out.mkdir(parents=True, exist_ok=True)
        return Path(shutil.copyfile(drawn[0], out / name))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m wild_drive.figures", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--ckpt",
        default="logs/demo/train",
        help="a checkpoint, or a training run's folder (its final checkpoint); default: the demo's run",
    )
    parser.add_argument("--data-dir", default="data", help="the folder holding orc2p/ (default: data, the demo's)")
    parser.add_argument("--out", default="docs/images", help="where the pictures go (default: docs/images)")
    args = parser.parse_args(argv)
    try:
        ckpt = checkpoint_file(Path(args.ckpt)).resolve()
    except FileNotFoundError as missing:
        parser.error(
            f"no checkpoint to draw from ({missing}): run `make demo` first, or pass a checkpoint "
            "(make figures CKPT=RUN/phase2/checkpoints/last.ckpt)"
        )
    try:
        for name in FIGURES:
            print(f"[figures] {draw_figure(name, ckpt, Path(args.data_dir).resolve(), Path(args.out))}", flush=True)
    except subprocess.CalledProcessError as failed:
        print(f"[figures] stopped: predict failed (exit {failed.returncode}); its error is above", file=sys.stderr)
        return failed.returncode or 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
