"""Bridges on the same encoders: one encoder stage per seed, each experiment's rows from it, then clean, shuffled-bridge
and sensor-failure evaluations of each, and a table per seed. Every step is skipped when its output is complete, and an
interrupted training resumes, so the command can be run again until it finishes.

    .venv/bin/python scripts/bridge_comparison.py --data-dir data --runs logs/compare --seeds 0 1 2 \\
        --experiments wild_drive_tiny qformer_tiny --router-experiments wild_drive_tiny_route_loss

Layout: ``RUNS/seedN/encoders`` (``phase=encoders``), ``RUNS/seedN/EXPERIMENT/train`` (``encoders_from`` that stage; a
router experiment's phase 2 from the first experiment's phase 1),
``RUNS/seedN/EXPERIMENT/EVALUATION.json`` for the evaluations below (``python -m wild_drive.eval``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EVALUATIONS = {  # name -> eval overrides
    "clean": [],
    "shuffled_bridge": ["bridge_tokens=shuffled"],
    "camera_blackout": ["corruption=camera_blackout", "severity=5"],
    "lidar_failure": ["corruption=lidar_failure", "severity=5"],
}


def run_seed(py: str, data: Path, root: Path, seed: int, experiments: list[str],
             router_experiments: list[str] = ()) -> dict[str, dict[str, dict]]:
    from wild_drive.demo import _run, final_checkpoint
    from wild_drive.training.run import finished_phase

    encoders = root / "encoders"
    common = [f"paths.data_dir={data}", f"seed={seed}", "test=false", "ckpt_path=last"]
    if not (encoders / "metrics.json").is_file():
        _run([py, "-m", "wild_drive.train", f"+experiment={experiments[0]}", *common, "phase=encoders",
              f"hydra.run.dir={encoders}"])
    stage = encoders / "phase1" / "checkpoints" / "last.ckpt"
    reports: dict[str, dict[str, dict]] = {}
    for experiment in [*experiments, *router_experiments]:
        train_dir = root / experiment / "train"
        if experiment in router_experiments:  # phase 2 alone, from the first experiment's phase 1
            start = [f"init_from='{finished_phase(root / experiments[0] / 'train' / 'phase1')['best']}'"]
        else:
            start = [f"encoders_from='{stage}'"]
        if not (train_dir / "metrics.json").is_file():
            _run([py, "-m", "wild_drive.train", f"+experiment={experiment}", *common, *start, f"hydra.run.dir={train_dir}"])
        best = final_checkpoint(train_dir)
        reports[experiment] = {}
        for name, overrides in EVALUATIONS.items():
            output = root / experiment / f"{name}.json"
            if not output.is_file():
                _run([py, "-m", "wild_drive.eval", f"ckpt='{best}'", f"paths.data_dir={data}", "split=testing", *overrides,
                      f"output_file={output}", f"hydra.run.dir={root / experiment / ('eval_' + name)}",
                      f"predictions_file={root / experiment / (name + '_predictions.jsonl')}"])
            reports[experiment][name] = json.loads(output.read_text())
    return reports


def seed_table(seed: int, reports: dict[str, dict[str, dict]]) -> str:
    from wild_drive.batch import SLOTS

    lines = [f"seed {seed} | evaluation | " + " | ".join(SLOTS) + " | mean | FDE@10s | routing l / c / lc"]
    for experiment, evaluations in reports.items():
        for name, report in evaluations.items():
            accuracy = report["slot_accuracy"]
            share = report.get("routing_share")
            routing = " / ".join(f"{100 * share[e]:.0f}" for e in ("lidar", "camera", "fusion")) if share else "-"
            cells = [f"{100 * accuracy[s]:.1f}" for s in (*SLOTS, "mean")]
            lines.append(" | ".join([experiment, name, *cells, f"{report['planning']['fde_10s']:.2f}", routing]))
    majority = next(iter(next(iter(reports.values())).values()))["baselines"]["majority_class"]["slot_accuracy"]
    lines.append(" | ".join(["majority class", "-", *(f"{100 * majority[s]:.1f}" for s in (*SLOTS, "mean")), "-", "-"]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="data", help="the folder holding orc2p/ (make demo's)")
    parser.add_argument("--runs", default="logs/compare")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--experiments", nargs="+", default=["wild_drive_tiny", "qformer_tiny"],
                        help="conf/experiment names sharing the first one's encoder stage")
    parser.add_argument("--router-experiments", nargs="*", default=["wild_drive_tiny_route_loss"],
                        help="phase-2 experiments that start from the first experiment's phase-1 checkpoint")
    args = parser.parse_args(argv)
    data, runs = Path(args.data_dir).resolve(), Path(args.runs).resolve()
    for seed in args.seeds:
        print("\n" + seed_table(seed, run_seed(sys.executable, data, runs / f"seed{seed}", seed, args.experiments,
                                                   args.router_experiments)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
