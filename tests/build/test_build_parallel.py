"""The builder's parallel and restartable modes: two workers write what one writes; a build SIGKILLed after its first
part landed, rerun, writes what an uninterrupted build writes without redoing that sequence; a part cut short or of
another fingerprint is built again."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
from pathlib import Path

import pytest

from wild_drive.build import parts, sequence
from wild_drive.build.pipeline import build_benchmark

SPLITS = ["training", "testing"]  # three sequences of the tiny world: two train the vocabulary, one is another split
OUTPUTS = ("training.jsonl", "testing.jsonl", "trajectory_set.npy", "anchors.npy")


def _build(root: Path, out: Path, **options) -> dict:
    return build_benchmark(root, out, poses="file", splits=SPLITS, progress=False, **options)


def _same_benchmark(out: Path, reference: Path) -> None:
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    meta = [json.loads((folder / "metadata.json").read_text()) for folder in (out, reference)]
    for m in meta:
        m.pop("created"), m.pop("timing")
    assert meta[0] == meta[1]
    assert not (out / parts.FOLDER).exists()  # a complete benchmark keeps no parts


def _counting(monkeypatch, calls: Path, kill_at: int | None = None) -> None:
    """Every sequence pass appends its process id to ``calls``; pass number ``kill_at`` SIGKILLs its process."""
    real = sequence.process_sequence

    def counted(seq, **kwargs):
        with calls.open("a") as fh:
            fh.write(f"{os.getpid()} {seq.split}/{seq.name}\n")
        if kill_at is not None and len(calls.read_text().splitlines()) == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(seq, **kwargs)

    monkeypatch.setattr(sequence, "process_sequence", counted)


def _passes(calls: Path) -> list[str]:
    return calls.read_text().splitlines() if calls.exists() else []


@pytest.fixture(scope="module")
def serial(tiny_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "orc2p"
    meta = _build(tiny_world, out)
    assert meta["timing"]["sequences_built"] == 3 and meta["counts"]["training"]["samples"] > 0
    return out


def test_two_workers_write_what_one_writes(tiny_world, serial, tmp_path, monkeypatch):
    calls = tmp_path / "calls.txt"
    _counting(monkeypatch, calls)  # forked workers inherit the patch
    meta = _build(tiny_world, tmp_path / "orc2p", workers=2)
    _same_benchmark(tmp_path / "orc2p", serial)
    ran = _passes(calls)
    assert sorted(line.split()[1] for line in ran) == [
        "testing/syn000_te000",
        "training/syn000_tr000",
        "training/syn000_tr001",
    ]
    assert str(os.getpid()) not in {line.split()[0] for line in ran}  # the passes ran in the workers
    assert meta["timing"]["workers"] == 2


def _killed_build(root: Path, out: Path, calls: Path, monkeypatch) -> None:
    """A build in a forked child, SIGKILLed as its second pass starts (the first one's part has landed)."""
    _counting(monkeypatch, calls, kill_at=2)
    child = mp.get_context("fork").Process(target=_build, args=(root, out))
    child.start()
    child.join(120)
    monkeypatch.undo()
    assert child.exitcode == -signal.SIGKILL
    assert sorted(p.name for p in out.iterdir()) == ["fingerprint.json", parts.FOLDER]  # no manifest, no metadata


def test_a_killed_build_reruns_to_the_uninterrupted_result_reusing_its_part(tiny_world, serial, tmp_path, monkeypatch):
    out, calls = tmp_path / "orc2p", tmp_path / "calls.txt"
    _killed_build(tiny_world, out, calls, monkeypatch)
    first = _passes(calls)[0].split()[1]
    assert (out / parts.FOLDER / f"{first}.jsonl").is_file()
    logged: list[str] = []
    _counting(monkeypatch, rerun := tmp_path / "rerun.txt")
    meta = _build(tiny_world, out, log=logged.append)
    _same_benchmark(out, serial)
    assert first not in [line.split()[1] for line in _passes(rerun)] and len(_passes(rerun)) == 2
    assert "1 of 3 sequences already built (whole parts of this fingerprint): reused" in logged
    assert (meta["timing"]["sequences_built"], meta["timing"]["sequences_reused"]) == (2, 1)


@pytest.mark.parametrize("damage", ["cut short", "another fingerprint"])
def test_a_part_cut_short_or_of_another_fingerprint_is_built_again(tiny_world, serial, tmp_path, monkeypatch, damage):
    out, calls = tmp_path / "orc2p", tmp_path / "calls.txt"
    _killed_build(tiny_world, out, calls, monkeypatch)
    (part,) = (out / parts.FOLDER).rglob("*.jsonl")
    lines = part.read_text().splitlines(keepends=True)
    if damage == "cut short":
        lines = lines[:-1]
    else:
        lines[0] = json.dumps({**json.loads(lines[0]), "fingerprint": "0" * 16}) + "\n"
    part.write_text("".join(lines))
    _counting(monkeypatch, rerun := tmp_path / "rerun.txt")
    meta = _build(tiny_world, out)
    _same_benchmark(out, serial)
    assert len(_passes(rerun)) == 3 and meta["timing"]["sequences_reused"] == 0


def test_workers_must_be_a_positive_integer(tiny_world, tmp_path):
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        _build(tiny_world, tmp_path / "orc2p", workers=0)
