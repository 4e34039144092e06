"""``ManifestRecords``: the records of a manifest read from the file when asked, the same as parsing every line;
a file changed since it was opened is refused; forked readers and pickled copies read the same records; the memory
benchmark runs and prints its figures."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from wild_drive.data.manifest_check import ManifestError
from wild_drive.data.manifest_records import ManifestRecords

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))
from manifest_memory import synthetic_record  # noqa: E402


@pytest.fixture
def manifest(tmp_path) -> Path:
    lines = [json.dumps(synthetic_record(i, 3), separators=(",", ":")) for i in range(7)]
    lines.insert(3, "   ")  # a blank line is no record
    path = tmp_path / "training.jsonl"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _parsed(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def test_records_by_index_slice_and_in_order_equal_the_parsed_lines(manifest):
    records, want = ManifestRecords(manifest), _parsed(manifest)
    assert len(records) == len(want) == 7
    assert [records[i] for i in range(7)] == want == list(records)
    assert records[-1] == want[-1] and records[2:5] == want[2:5]
    assert records.sequences == {("training", f"seq{k:04d}") for k in range(3)}
    with pytest.raises(IndexError):
        records[7]


def test_a_bad_record_names_its_line_at_opening(manifest):
    lines = manifest.read_text().splitlines()
    bad = json.loads(lines[5])
    bad["action"] = "fly"
    lines[5] = json.dumps(bad)
    manifest.write_text("\n".join(lines) + "\n")
    with pytest.raises(ManifestError, match=rf"{manifest}:6: field 'action' is 'fly'"):
        ManifestRecords(manifest)


def test_a_manifest_rebuilt_after_opening_is_refused(manifest):
    records = pickle.loads(pickle.dumps(ManifestRecords(manifest)))  # a copy opens the file at its first read
    manifest.write_text(manifest.read_text().replace("seq0001", "seq0009"))  # same size, other records
    os.utime(manifest, ns=(1, 1))
    with pytest.raises(RuntimeError, match="changed since it was opened"):
        records[0]


def _read_in_child(records: ManifestRecords, queue) -> None:
    queue.put([records[i] for i in (4, 0, 6)])


def test_forked_and_pickled_readers_read_the_same_records(manifest):
    records, want = ManifestRecords(manifest), _parsed(manifest)
    assert records[1] == want[1]  # the parent's file is open before the fork
    queue = mp.get_context("fork").Queue()
    child = mp.get_context("fork").Process(target=_read_in_child, args=(records, queue))
    child.start()
    got = queue.get(timeout=60)
    child.join(60)
    assert got == [want[4], want[0], want[6]]
    assert records[3] == want[3]  # the parent's reads are unaffected by the child's
    assert list(pickle.loads(pickle.dumps(records))) == want


def test_memory_benchmark_prints_both_ways(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(REPO / "src"), os.environ.get("PYTHONPATH"))))}
    run = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "manifest_memory.py"), "--records", "300"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    assert lines[0].startswith("manifest: 300 synthetic records")
    assert [line.split()[0] for line in lines[1:]] == ["list", "dataset"]
    assert all("for 300 records" in line for line in lines[1:])
