"""``EncoderTokens``: which transforms a cache covers, what a sample gets from it, and that only a whole file of the
same fingerprint is ever read."""

from __future__ import annotations

import pytest
import torch

from wild_drive.data import encoder_tokens
from wild_drive.data.augment.mirror import Mirror
from wild_drive.data.corruptions.base import build_corruption
from wild_drive.data.corruptions.modality_drop import ModalityDrop
from wild_drive.data.encoder_tokens import (
    EncoderTokens,
    exact_storage,
    load,
    token_states,
)

MADE_BY = {"step": "encoder_tokens", "config": {"kind": "lidar"}, "inputs": {"weights": "a" * 16}}


def _store(made_by=MADE_BY, frames: int = 3) -> EncoderTokens:
    tokens = (
        torch.arange(2 * frames * 2 * 3 * 4, dtype=torch.float32).reshape(2, frames, 2, 3, 4) / 7.0
    )  # not bf16-exact
    return EncoderTokens(
        kind="lidar",
        fingerprint=made_by,
        states=("plain", "mirrored"),
        tokens=tokens,
        dropped=torch.full((2, 3, 4), -1.0),
        dtype=torch.float32,
    )


def test_the_states_cover_the_mirror_and_the_drop_and_nothing_else():
    assert token_states([]) == ("plain",)
    assert token_states([ModalityDrop()]) == ("plain",)
    assert token_states([Mirror(), ModalityDrop()]) == ("plain", "mirrored")
    assert token_states([build_corruption("gaussian_noise", severity=3)]) is None  # a corruption: the encoders run
    assert token_states([lambda sample, seed: sample]) is None  # an unknown transform may change the sensors
    assert token_states([Mirror(), Mirror()]) is None


def test_mirror_says_which_state_a_sample_is_in():
    sample = {
        "image": torch.rand(3, 4, 6),
        "points": torch.rand(5, 5),
        "cam_K": torch.eye(3),
        "cam_RT": torch.eye(4),
        "waypoints": torch.rand(4, 2),
        "velocity": torch.rand(2),
        "labels": {
            "weather": "sunny",
            "illumination": "bright_light",
            "availability": "blocked",
            "free_space": "right",
            "terrain": "sand",
            "difficulty": "hard",
            "obstacle": "rock",
            "obstacle_direction": "front",
            "obstacle_distance": "mid",
            "action": "turn_left",
        },
    }
    once = Mirror(p=1.0)(sample, seed=0)
    assert once["mirrored"] is True and encoder_tokens.state_of(once) == "mirrored"
    assert Mirror(p=1.0)(once, seed=0)["mirrored"] is False
    assert encoder_tokens.state_of(Mirror(p=0.0)(sample, seed=0)) == "plain"


def test_a_sample_gets_its_states_grid_and_a_dropped_sensor_the_dropped_grid():
    store = _store()
    assert torch.equal(store.grid(2, {"mirrored": True, "lidar_present": True}), store.tokens[1, 2])
    assert torch.equal(store.grid(1, {"lidar_present": True, "camera_present": False}), store.tokens[0, 1])
    dropped = store.grid(1, {"mirrored": True, "lidar_present": False})
    assert torch.equal(dropped, torch.full((2, 3, 4), -1.0))
    dropped.add_(5.0)
    store.grid(0, {}).add_(5.0)
    assert torch.equal(store.dropped, torch.full((2, 3, 4), -1.0)) and torch.equal(store.tokens, _store().tokens)
    plain_only = EncoderTokens(
        kind="lidar",
        fingerprint=MADE_BY,
        states=("plain",),
        tokens=store.tokens[:1],
        dropped=store.dropped,
        dtype=torch.float32,
    )
    with pytest.raises(ValueError, match="mirrored sample"):
        plain_only.grid(0, {"mirrored": True})


def test_bf16_storage_only_where_it_is_exact():
    exact = torch.tensor([1.0, 0.5, -3.0, 1.0 + 2**-7])  # 8 significant bits
    assert exact_storage(exact).dtype == torch.bfloat16 and torch.equal(exact_storage(exact).float(), exact)
    inexact = torch.tensor([1.0, 1.0 + 2**-9])
    assert exact_storage(inexact).dtype == torch.float32


def test_a_store_is_read_back_only_under_its_own_fingerprint(tmp_path):
    path = tmp_path / "lidar-training.pt"
    store = _store()
    store.save(path)
    back = load(path, MADE_BY, frames=3)
    assert back is not None and back.states == store.states and back.dtype == torch.float32
    assert torch.equal(back.tokens, store.tokens) and torch.equal(back.dropped, store.dropped)
    other = {**MADE_BY, "inputs": {"weights": "b" * 16}}  # another encoder checkpoint's weights
    assert load(path, other, frames=3) is None
    assert load(path, MADE_BY, frames=4) is None  # another manifest's frame count
    assert load(tmp_path / "absent.pt", MADE_BY, frames=3) is None


def test_bf16_exact_tokens_come_back_in_the_encoders_dtype(tmp_path):
    tokens = torch.tensor([0.5, -2.0, 3.0]).repeat(24).reshape(1, 3, 2, 3, 4)
    EncoderTokens(
        kind="camera", fingerprint=MADE_BY, states=("plain",), tokens=tokens, dropped=tokens[0, 0], dtype=torch.float32
    ).save(tmp_path / "c.pt")
    back = load(tmp_path / "c.pt", MADE_BY, frames=3)
    assert back.tokens.dtype == torch.bfloat16  # half the file
    grid = back.grid(1, {})
    assert grid.dtype == torch.float32 and torch.equal(grid, tokens[0, 1])


def test_an_interrupted_write_leaves_nothing_that_is_read(tmp_path, monkeypatch):
    path = tmp_path / "lidar-training.pt"

    def dies_half_way(payload, fh):
        fh.write(b"PK\x03\x04" + b"\0" * 1000)  # the start of a zip archive, then the process dies
        raise KeyboardInterrupt

    monkeypatch.setattr(encoder_tokens.torch, "save", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        _store().save(path)
    assert not path.exists() and list(tmp_path.iterdir()) == []  # neither the file nor a temporary one is left
    monkeypatch.undo()
    _store().save(path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # a file cut short by other means
    assert load(path, MADE_BY, frames=3) is None
