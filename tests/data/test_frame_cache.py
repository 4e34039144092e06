"""``cache_frames``: a frame is read from its files once, every later sample equals a fresh read, and a transform
that edits a sample in place leaves the cached frame as it was read."""

from __future__ import annotations

import shutil

import pytest
import torch

from wild_drive.data.dataset import ORC2PDataset


def _scribble(sample, seed):
    """A transform that edits the sample's tensors in place (as a corruption may)."""
    for key in ("image", "points", "freespace"):
        if sample[key] is not None:
            sample[key].mul_(-1.0).add_(7.0)
    return sample


def _same(a: dict, b: dict) -> bool:
    for key, value in a.items():
        if torch.is_tensor(value):
            if not torch.equal(value, b[key]):
                return False
        elif value != b[key]:
            return False
    return True


@pytest.fixture
def copied_world(tiny_orc2p, tmp_path):
    """A copy of the tiny world and its benchmark, whose files a test may delete."""
    import json

    data = tmp_path / "data"
    shutil.copytree(tiny_orc2p, data)
    meta = json.loads((data / "orc2p" / "metadata.json").read_text())
    world = tmp_path / "world"
    shutil.copytree(meta["root"], world)
    meta["root"] = str(world)
    (data / "orc2p" / "metadata.json").write_text(json.dumps(meta))
    return data / "orc2p" / "training.jsonl", world


def test_cached_frames_are_read_once_and_stay_as_read(copied_world):
    manifest, world = copied_world
    plain = ORC2PDataset(manifest, freespace=True, obstacle_location=True)
    cached = ORC2PDataset(manifest, freespace=True, obstacle_location=True, cache_frames=True, transforms=[_scribble])
    reference = ORC2PDataset(manifest, freespace=True, obstacle_location=True, transforms=[_scribble])
    first = [cached[i] for i in range(len(cached))]  # fills the cache, each sample scribbled on
    assert all(_same(a, reference[i]) for i, a in enumerate(first))
    fresh = [plain[i] for i in range(len(plain))]
    for split_dir in ("training", "validation", "testing"):  # no file is left to read
        shutil.rmtree(world / split_dir, ignore_errors=True)
    cached.transforms = []
    assert all(_same(cached[i], fresh[i]) for i in range(len(cached)))  # the scribbles did not reach the cache
    with pytest.raises(FileNotFoundError, match="is not under its root") as missing:
        ORC2PDataset(manifest)  # without the cache the files are needed: their folders are checked when it opens
    assert str(world) in str(missing.value)
