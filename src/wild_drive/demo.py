"""``python -m wild_drive.demo`` (``make demo``): the embedded default, end to end, on the CPU.

1. the ``mini`` synthetic off-road world in the ORAD-3D layout  (``python -m wild_drive.synth``)
2. the OR-C2P benchmark built from it                            (``python -m wild_drive.build``)
3. the encoder stage, then ``wild_drive_tiny`` from its encoders, phase 1 then phase 2 (``python -m wild_drive.train``)
4. the test split evaluated, next to the in-run baselines, and again with every frame's bridge tokens swapped for
   another sequence's frame's (``bridge_tokens=shuffled``): what the captions lose then, they read from the bridge

Each step is the real command line, printed before it runs. Every step's output folder carries a fingerprint of what
made it (``wild_drive.fingerprint``): a step whose output is complete and of the same fingerprint keeps it, an
interrupted one continues (training resumes from ``last.ckpt``), and one made otherwise (another preset, seed,
experiment or code revision) stops the demo with the difference (``--overwrite`` replaces a stale world and benchmark;
a training folder is never deleted: pass another ``--run-dir``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path


def _run(args: list[str]) -> None:
    print(f"\n$ {shlex.join(['python', *args[1:]])}", flush=True)
    start = time.perf_counter()
    subprocess.run(args, check=True)
    print(f"[demo] done in {time.perf_counter() - start:.0f} s", flush=True)


def build_synthetic(data: Path, preset: str, seed: int, *, overwrite: bool = False) -> Path:
    """The ``preset`` world in ``data/synth-<preset>`` and its OR-C2P in ``data/orc2p`` (returned), each by its real
    command line, printed before it runs. Each command keeps an output of its own fingerprint and refuses (or, with
    ``overwrite``, replaces) another; a failed one raises :class:`subprocess.CalledProcessError`."""
    world, benchmark = data / f"synth-{preset}", data / "orc2p"
    extra = ["overwrite=true"] if overwrite else []
    _run([sys.executable, "-m", "wild_drive.synth", f"preset={preset}", f"out_dir={world}", f"seed={seed}", *extra])
    # poses.txt: ORAD-3D ships KISS-ICP poses there; the synthetic world writes ground truth
    _run([sys.executable, "-m", "wild_drive.build", f"root={world}", f"out_dir={benchmark}", "poses=file", *extra])
    return benchmark


def stale_world(world: Path, preset: str, seed: int) -> str | None:
    """Why a complete world in ``world`` is not the one ``preset`` and ``seed`` would write (None: it is).

    Compares the seed, the splits and the ``world`` block of its ``world.json`` with the synth config
    composed for the preset, and the format of its ``labels/`` (``labels_format``), so a data folder left by an older
    preset or generator is not reused silently. A world option
    that its ``world.json`` lacks (added to ``conf/synth.yaml`` since) counts as that option's default there,
    whose value reproduces the generator the option did not exist in."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("synth", overrides=[f"preset={preset}", f"out_dir={world}", f"seed={seed}"])
    wanted = OmegaConf.to_container(cfg, resolve=True)
    try:
        written = json.loads((world / "world.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return f"{world / 'world.json'} is unreadable ({exc})"
    have = {"seed": written.get("seed"), **{k: written.get("config", {}).get(k) for k in ("splits", "world")}}
    if isinstance(have["world"], dict):  # options added since it was written: the default is how it was written
        from wild_drive.synth.presets import base_config

        defaults = OmegaConf.to_container(base_config().world, resolve=True)
        have["world"] = {**{k: v for k, v in defaults.items() if k not in have["world"]}, **have["world"]}
    for key in ("seed", "splits", "world"):
        if have[key] != wanted[key]:
            return f"{key} {have[key]!r} where preset {preset!r} with seed {seed} gives {wanted[key]!r}"
    from wild_drive.synth.labels import LABELS_FORMAT

    labels_format = written.get("labels_format", 1)  # 1: written before world.json recorded it
    if labels_format != LABELS_FORMAT:
        return (
            f"labels format {labels_format} where this version writes {LABELS_FORMAT} "
            "(wild_drive.synth.labels.LABELS_FORMAT)"
        )
    return None


def kernels_note(device: str, bf16_fast: bool) -> str:
    """What the demo's kernels will run on, and what that costs (the timings in docs/experiments.md): ``device`` is the type of the
    device Lightning's ``accelerator=auto`` picks (``cuda`` or ``cpu``), ``bf16_fast`` whether bf16 matmuls have
    hardware support there (``wild_drive.models.precision.bf16_is_fast``)."""
    if device != "cpu":
        return f"[demo] training on {device} (Lightning's accelerator=auto)"
    if bf16_fast:
        return (
            "[demo] this CPU has bf16 matmul hardware (AMX / AVX512-BF16): the LM head and the BEV CNN run in bf16 "
            "(`auto`); docs/experiments.md says what the demo took on 2 cores"
        )
    return (
        "[demo] this CPU has no bf16 matmul hardware (AMX / AVX512-BF16), so every kernel runs in float32: "
        "slower than the 2-core timings with bf16 in docs/experiments.md"
    )


def _kernels_note() -> str:
    import torch

    from wild_drive.models.precision import bf16_is_fast

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return kernels_note(device.type, bf16_is_fast(device))


def final_checkpoint(train_dir: Path) -> str:
    """The checkpoint a training run ended with: the best of its last phase (phase 2 after phase 1, or the one phase
    of a one-phase experiment such as ``qformer_tiny``)."""
    from wild_drive.training.run import finished_phase

    for phase_dir in sorted(train_dir.glob("phase*"), key=lambda p: p.name, reverse=True):
        finished = finished_phase(phase_dir)
        if finished is not None:
            return finished["best"]
    raise FileNotFoundError(f"{train_dir}: no phase*/done.json, the training run finished no phase")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m wild_drive.demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--data-dir", default="data", help="where the world and the benchmark are written (default: data)"
    )
    parser.add_argument("--run-dir", default="logs/demo", help="training / evaluation output (default: logs/demo)")
    parser.add_argument("--preset", default="mini")
    parser.add_argument("--experiment", default="wild_drive_tiny")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--overwrite", action="store_true", help="replace a world / benchmark made with other settings")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for the training run")
    args = parser.parse_args(argv)
    py = sys.executable
    data, run = Path(args.data_dir).resolve(), Path(args.run_dir).resolve()
    world, benchmark = data / f"synth-{args.preset}", data / "orc2p"
    total = time.perf_counter()
    print(_kernels_note(), flush=True)

    if (world / "world.json").is_file() and not args.overwrite:
        reason = stale_world(world, args.preset, args.seed)
        if reason:
            parser.error(
                f"the world in {world} was written with other settings ({reason}); "
                f"pass --overwrite to replace it and {benchmark} (built from it), or another --data-dir"
            )
    try:
        build_synthetic(data, args.preset, args.seed, overwrite=args.overwrite)
        train = [
            py,
            "-m",
            "wild_drive.train",
            f"+experiment={args.experiment}",
            f"paths.data_dir={data}",
            f"seed={args.seed}",
            "test=false",
            *args.overrides,
        ]
        encoders_dir, train_dir = run / "encoders", run / "train"
        _run([*train, "phase=encoders", f"hydra.run.dir={encoders_dir}", "ckpt_path=auto"])
        _run(
            [
                *train,
                f"encoders_from='{encoders_dir / 'phase1' / 'checkpoints' / 'last.ckpt'}'",
                f"hydra.run.dir={train_dir}",
                "ckpt_path=auto",
            ]
        )
    except subprocess.CalledProcessError as failed:
        print(
            f"[demo] stopped: {shlex.join(['python', *failed.cmd[1:]])} failed (exit {failed.returncode}); "
            "its error is above",
            file=sys.stderr,
        )
        return failed.returncode or 1
    best = final_checkpoint(train_dir)
    outputs = {"own": run / "test_metrics.json", "shuffled": run / "test_metrics_shuffled_bridge.json"}
    for tokens, output in outputs.items():
        _run(
            [
                py,
                "-m",
                "wild_drive.eval",
                f"ckpt='{best}'",
                f"paths.data_dir={data}",
                "split=testing",
                f"bridge_tokens={tokens}",
                f"output_file={output}",
                f"hydra.run.dir={run / ('eval' if tokens == 'own' else 'eval_shuffled')}",
            ]
        )
    print("\n" + summary_table({name: json.loads(path.read_text()) for name, path in outputs.items()}))
    print(f"\n[demo] finished in {(time.perf_counter() - total) / 60:.1f} min; metrics: {outputs['own']}")
    return 0


def summary_table(reports: dict) -> str:
    """The demo's closing table: the model reading its own bridge tokens, reading another frame's, and the majority."""
    from wild_drive.batch import SLOTS

    own = reports["own"]
    rows = [
        ("Wild-Drive (tiny)", own["slot_accuracy"], own["planning"]["fde_10s"]),
        ("  bridge tokens shuffled", reports["shuffled"]["slot_accuracy"], reports["shuffled"]["planning"]["fde_10s"]),
        ("majority class", own["baselines"]["majority_class"]["slot_accuracy"], None),
        ("constant velocity", None, own["baselines"]["constant_velocity"]["planning"]["fde_10s"]),
    ]
    lines = [" | ".join(["test split", *SLOTS, "mean", "FDE@10s (m)"])]
    for name, accuracy, fde in rows:
        cells = [f"{100 * accuracy[s]:.1f}" if accuracy else "-" for s in (*SLOTS, "mean")]
        lines.append(" | ".join([name, *cells, f"{fde:.2f}" if fde is not None else "-"]))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
