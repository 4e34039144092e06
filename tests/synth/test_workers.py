"""``workers=2`` (the mini preset's, the demo's world) renders the same world as one process, byte for byte."""

from __future__ import annotations

import json
from pathlib import Path


def test_two_worker_processes_write_the_same_world(tiny_world, tmp_path):
    from wild_drive.synth import make_world

    parallel = make_world(tmp_path, preset="tiny", seed=0, workers=2)
    files = sorted(p.relative_to(tiny_world) for p in tiny_world.rglob("*") if p.is_file() and p.name != "world.json")
    assert len(files) > 20
    assert files == sorted(
        p.relative_to(parallel) for p in parallel.rglob("*") if p.is_file() and p.name != "world.json"
    )
    differ = [str(f) for f in files if (tiny_world / f).read_bytes() != (parallel / f).read_bytes()]
    assert not differ, f"{len(differ)} files differ, e.g. {differ[:3]}"
    serial, other = (json.loads(Path(root, "world.json").read_text()) for root in (tiny_world, parallel))
    assert serial["sequences"] == other["sequences"]
    assert (serial["config"]["workers"], other["config"]["workers"]) == (1, 2)
