"""``python -m wild_drive.demo`` does not reuse a world written with other settings, and evaluates the last phase."""

from __future__ import annotations

import shutil

import pytest

from wild_drive.demo import final_checkpoint, kernels_note, main, stale_world
from wild_drive.synth.labels import LABELS_FORMAT


def test_a_world_matches_its_own_preset_and_seed_only(tiny_world):
    assert stale_world(tiny_world, "tiny", 0) is None
    assert "seed" in stale_world(tiny_world, "tiny", 1)
    assert "splits" in stale_world(tiny_world, "mini", 0)


def test_a_world_written_before_an_option_existed_matches_where_the_option_is_at_its_default(tiny_world, tmp_path):
    import json

    world = tmp_path / "world"
    shutil.copytree(tiny_world, world)
    meta = json.loads((world / "world.json").read_text())
    del (
        meta["config"]["world"]["first_event_m"],
        meta["config"]["world"]["block_offset_m"],
    )  # as an older generator wrote it
    (world / "world.json").write_text(json.dumps(meta))
    assert stale_world(world, "tiny", 0) is None
    meta["config"]["world"]["block_probability"] = 0.9  # a value the preset does not give
    (world / "world.json").write_text(json.dumps(meta))
    assert "world" in stale_world(world, "tiny", 0)
    del meta["config"]["world"]["block_probability"], meta["labels_format"]  # labels written before obstacles_ahead
    (world / "world.json").write_text(json.dumps(meta))
    assert stale_world(world, "tiny", 0).startswith(f"labels format 1 where this version writes {LABELS_FORMAT}")


def test_demo_stops_on_a_stale_world_before_running_anything(tiny_world, tmp_path, capsys):
    world = tmp_path / "synth-mini"
    shutil.copytree(tiny_world, world)
    (world / ".complete").touch()
    with pytest.raises(SystemExit) as stop:
        main(["--data-dir", str(tmp_path), "--run-dir", str(tmp_path / "run")])
    assert stop.value.code == 2
    out, err = capsys.readouterr()
    assert "was written with other settings" in err and "splits" in err and str(world) in err
    assert out.startswith("[demo] ") and out.count("\n") == 1  # the kernels note, and nothing run
    assert not (tmp_path / "orc2p").exists() and not (tmp_path / "run").exists()


def test_the_final_checkpoint_is_the_last_phase_s_best(tmp_path):
    import json

    with pytest.raises(FileNotFoundError, match="finished no phase"):
        final_checkpoint(tmp_path)
    for phase in (1, 2):
        (tmp_path / f"phase{phase}").mkdir()
    (tmp_path / "phase1" / "done.json").write_text(json.dumps({"best": "p1.ckpt", "metrics": {}}))
    assert final_checkpoint(tmp_path) == "p1.ckpt"  # a one-phase experiment
    (tmp_path / "phase2" / "done.json").write_text(json.dumps({"best": "p2.ckpt", "metrics": {}}))
    assert final_checkpoint(tmp_path) == "p2.ckpt"


def test_the_kernels_note_says_what_the_hardware_costs():
    assert "no bf16 matmul hardware" in kernels_note("cpu", False) and "float32" in kernels_note("cpu", False)
    assert "run in bf16" in kernels_note("cpu", True) and "no bf16" not in kernels_note("cpu", True)
    assert kernels_note("cuda", True).startswith("[demo] training on cuda")


def test_every_step_runs_its_own_command_and_a_refusal_stops_the_demo(tmp_path, monkeypatch, capsys):
    """Nothing is skipped because its files are there (each command keeps or refuses what its fingerprint says), the
    training steps resume with ``ckpt_path=auto``, and a step that refuses stops the demo with its exit code."""
    import json
    import subprocess

    import wild_drive.demo as demo

    ran = []

    def fake_run(args):
        ran.append(args[2])
        if args[2] == "wild_drive.train" and "phase=encoders" not in args and len(ran) > 4:
            raise subprocess.CalledProcessError(1, args)  # the second demo: its run folder holds another experiment
        for arg in args:
            if arg.startswith("output_file="):
                report = {
                    "slot_accuracy": None,
                    "planning": {"fde_10s": 1.0},
                    "baselines": {
                        "majority_class": {"slot_accuracy": None},
                        "constant_velocity": {"planning": {"fde_10s": 2.0}},
                    },
                }
                output = tmp_path / arg.split("=", 1)[1]
                output.parent.mkdir(parents=True, exist_ok=True)
                output.write_text(json.dumps(report))
        train = [a for a in args if a.startswith("ckpt_path=")]
        if args[2] == "wild_drive.train":
            assert train == ["ckpt_path=auto"], args

    monkeypatch.setattr(demo, "_run", fake_run)
    monkeypatch.setattr(demo, "final_checkpoint", lambda train_dir: str(train_dir / "best.ckpt"))
    monkeypatch.setattr(demo, "summary_table", lambda reports: "table")
    common = ["--data-dir", str(tmp_path / "data"), "--run-dir", "run"]
    monkeypatch.chdir(tmp_path)
    assert main(common) == 0
    assert ran == [
        "wild_drive.synth",
        "wild_drive.build",
        "wild_drive.train",
        "wild_drive.train",
        "wild_drive.eval",
        "wild_drive.eval",
    ]
    assert main([*common, "--experiment", "qformer_tiny"]) == 1  # the same steps again; the training refuses
    assert ran[6:] == ["wild_drive.synth", "wild_drive.build", "wild_drive.train", "wild_drive.train"]
    assert "[demo] stopped" in capsys.readouterr().err
