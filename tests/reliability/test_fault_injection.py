"""Fault injection: synth, build, train and eval SIGKILLed at seeded random points, each rerun with the same command
until it finishes, end with what an uninterrupted run writes: the same world files, manifests, final parameters and
metrics; after every kill, each file a later step trusts is whole (or absent).

Each step runs in a forked child of this process (its imports already done here, so a child costs only its work) and
is killed after a delay drawn uniformly over most of the uninterrupted child's duration. A kill that finds its child
already finished does not count (the output is then removed and the window halved); the test asserts at least
``MIN_KILLS`` kills that hit a running step.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
import traceback
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

SEED = 39
MIN_KILLS = 20
ATTEMPTS = {"synth": 8, "build": 8, "train": 4, "eval": 3}
WORLD = dict(
    progress=False,
    splits={"training": 1, "validation": 1, "testing": 1},
    duration_s=0.6,
    lidar={"azimuth_res_deg": 4.0},
    margin_m=25.0,
    write_pcd=False,
    write_car_bin=False,
    write_dense_depth=False,
    image_width=64,
    image_height=36,
)
TRAIN = [
    "+experiment=smoke",
    "test=false",
    "ckpt_path=auto",
    "logger=none",
    "trainer.limit_train_batches=1",
    "trainer.limit_val_batches=1",
    "trainer.max_epochs=2",
    "phase.settings.phase2.max_epochs=1",
    "data.batch_size=2",
    "+trainer.enable_model_summary=false",
    "+trainer.enable_progress_bar=false",
    "max_new_tokens=8",
]


def _child(step) -> None:
    import torch

    torch.set_num_threads(1)  # no OpenMP pool in a forked child
    try:
        step()
    except BaseException:
        traceback.print_exc()
        os._exit(1)
    os._exit(0)


def _run(step, timeout: float = 300.0) -> float:
    """``step`` in a forked child to completion; its duration."""
    start = time.perf_counter()
    process = mp.get_context("fork").Process(target=_child, args=(step,))
    process.start()
    process.join(timeout)
    assert process.exitcode == 0, f"{step} failed (exit {process.exitcode})"
    return time.perf_counter() - start


def _kill_loop(step, attempts: int, window_s: float, rng: np.random.Generator, check, output: Path) -> int:
    """``attempts`` runs of ``step``, each SIGKILLed after a random delay (``check()`` after each), then one to the end;
    returns how many kills hit a running step. A run that finishes before its kill leaves nothing to interrupt (its
    output is kept from then on): ``output`` is removed and the window halved, so the next attempt is a fresh run."""
    kills = 0
    for _ in range(attempts):
        process = mp.get_context("fork").Process(target=_child, args=(step,))
        process.start()
        process.join(rng.uniform(0.02, 0.8) * window_s)
        if process.is_alive():
            process.kill()  # SIGKILL: no handler, no cleanup
            process.join()
            kills += 1
        else:
            assert process.exitcode == 0
            check()
            shutil.rmtree(output)
            window_s /= 2
        check()
    _run(step)
    check()
    return kills


def _whole(folder: Path, patterns=("*.json", "*.jsonl")) -> None:
    """Every trusted file under ``folder`` parses: nothing half-written is left where a reader looks."""
    for pattern in patterns:
        for path in folder.rglob(pattern):
            text = path.read_text()
            if path.suffix == ".jsonl":
                [json.loads(line) for line in text.splitlines()]
            else:
                json.loads(text)


def _files(root: Path) -> dict[str, bytes]:
    from wild_drive.atomic import is_temporary

    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file() and not is_temporary(p)
    }


def _train_cfg(data: Path, run: Path):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("train", overrides=[*TRAIN, f"paths.data_dir={data}"])
    OmegaConf.set_struct(cfg, False)
    cfg.paths.output_dir = str(run)
    return cfg


def _eval_cfg(ckpt: str, data: Path, out: Path):
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                f"ckpt={ckpt}",
                f"paths.data_dir={data}",
                f"paths.output_dir={out}",
                f"output_file={out / 'metrics.json'}",
                f"predictions_file={out / 'predictions.jsonl'}",
                "+trainer.enable_model_summary=false",
                "+trainer.enable_progress_bar=false",
            ],
        )


def test_killed_steps_rerun_to_the_uninterrupted_result(tmp_path, one_thread):
    import torch

    from wild_drive.build.pipeline import build_benchmark
    from wild_drive.synth import generate
    from wild_drive.synth.presets import load_config
    from wild_drive.training.checkpoint import load_checkpoint
    from wild_drive.training.evaluate import evaluate
    from wild_drive.training.run import build_phase, train

    rng = np.random.default_rng(SEED)
    world_cfg = load_config("tiny", **WORLD)
    ref, hit = tmp_path / "straight", tmp_path / "killed"
    kills = {}

    # synth
    synth_s = _run(lambda: generate(world_cfg, ref / "world", 0))
    kills["synth"] = _kill_loop(
        lambda: generate(world_cfg, hit / "world", 0),
        ATTEMPTS["synth"],
        synth_s,
        rng,
        lambda: _whole(hit / "world", ("world.json", "fingerprint.json")),
        hit / "world",
    )
    assert _files(hit / "world") == _files(ref / "world")

    # build
    def build(side: Path):
        return lambda: build_benchmark(
            side / "world", side / "data" / "orc2p", poses="file", progress=False, log=lambda *a: None
        )

    build_s = _run(build(ref))
    kills["build"] = _kill_loop(
        build(hit), ATTEMPTS["build"], build_s, rng, lambda: _whole(hit / "data" / "orc2p"), hit / "data" / "orc2p"
    )
    made, want = _files(hit / "data" / "orc2p"), _files(ref / "data" / "orc2p")
    assert made.keys() == want.keys()
    assert all(made[k] == want[k] for k in made if k != "metadata.json")  # manifests, trajectory set, anchors
    meta = [json.loads(m["metadata.json"]) for m in (made, want)]
    for m in meta:
        for volatile in ("created", "timing", "root"):
            m.pop(volatile)
    assert meta[0] == meta[1]

    # train
    build_phase(_train_cfg(ref / "data", ref / "run"), 1)  # the model's imports, here, so that a child has none to do
    train_s = _run(lambda: train(_train_cfg(ref / "data", ref / "run")))

    def checkpoints_whole():
        _whole(hit / "run")
        for path in (hit / "run").rglob("*.ckpt"):
            load_checkpoint(path)  # a partial checkpoint would not load

    kills["train"] = _kill_loop(
        lambda: train(_train_cfg(hit / "data", hit / "run")),
        ATTEMPTS["train"],
        0.5 * train_s,
        rng,
        checkpoints_whole,
        hit / "run",
    )
    assert json.loads((hit / "run" / "metrics.json").read_text()) == json.loads(
        (ref / "run" / "metrics.json").read_text()
    )
    for phase in ("phase1", "phase2"):
        done = [json.loads((side / "run" / phase / "done.json").read_text()) for side in (hit, ref)]
        assert Path(done[0]["best"]).name == Path(done[1]["best"]).name and done[0]["metrics"] == done[1]["metrics"]
        states = [torch.load(Path(d["best"]), map_location="cpu", weights_only=True)["state_dict"] for d in done]
        assert states[0].keys() == states[1].keys()
        different = [k for k in states[0] if not torch.equal(states[0][k], states[1][k])]
        assert not different, f"{phase}: {len(different)} tensors differ, e.g. {different[:3]}"

    # eval
    def evaluation(side: Path):
        best = json.loads((side / "run" / "phase2" / "done.json").read_text())["best"]
        return lambda: evaluate(_eval_cfg(best, side / "data", side / "eval"))

    eval_s = _run(evaluation(ref))
    kills["eval"] = _kill_loop(
        evaluation(hit), ATTEMPTS["eval"], eval_s, rng, lambda: _whole(hit / "eval"), hit / "eval"
    )
    reports = [json.loads((side / "eval" / "metrics.json").read_text()) for side in (hit, ref)]
    for report in reports:
        report.pop("checkpoint"), report["fingerprint"]["inputs"].pop("checkpoint")  # the run folders' paths
    assert reports[0] == reports[1]
    assert (hit / "eval" / "predictions.jsonl").read_bytes() == (ref / "eval" / "predictions.jsonl").read_bytes()

    print(
        f"kills that hit a running step: {kills} ({sum(kills.values())} in all); uninterrupted: synth {synth_s:.1f} s, "
        f"build {build_s:.1f} s, train {train_s:.1f} s, eval {eval_s:.1f} s"
    )
    assert sum(kills.values()) >= MIN_KILLS, kills
