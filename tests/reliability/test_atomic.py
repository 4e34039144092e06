"""Atomic writes: an interrupted write leaves the old file (or none) and no partial one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wild_drive.atomic import atomic_open, is_temporary, save_npy, write_json, write_jsonl


def test_an_error_mid_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "done.json"
    write_json(path, {"best": "a"})
    with pytest.raises(RuntimeError):
        with atomic_open(path) as fh:
            fh.write('{"best": "b", "metr')  # half a record, then the writer dies
            raise RuntimeError("killed")
    assert json.loads(path.read_text()) == {"best": "a"}
    assert [p.name for p in tmp_path.iterdir()] == ["done.json"]


def test_nothing_appears_before_the_write_completes(tmp_path):
    path = tmp_path / "split.jsonl"
    with atomic_open(path) as fh:
        fh.write('{"a": 1}\n')
        assert not path.exists()  # only the temporary, which readers never open
        (tmp,) = list(tmp_path.iterdir())
        assert is_temporary(tmp)
    assert path.read_text() == '{"a": 1}\n'


def test_jsonl_and_npy_round_trip(tmp_path):
    assert write_jsonl(tmp_path / "m.jsonl", [{"x": 1}, {"x": 2}]) == 2
    assert [json.loads(line) for line in (tmp_path / "m.jsonl").read_text().splitlines()] == [{"x": 1}, {"x": 2}]
    array = np.arange(6, dtype=np.float32).reshape(2, 3)
    save_npy(tmp_path / "a.npy", array)
    assert np.array_equal(np.load(tmp_path / "a.npy"), array)
