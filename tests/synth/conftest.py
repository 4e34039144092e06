"""Fixtures of the synthetic-world tests: the session ``tiny_world`` (tests/conftest.py) and single
scenes built in memory."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def world_root(tiny_world):
    return tiny_world


@pytest.fixture(scope="session")
def scene_factory():
    """(weather, illumination, **world overrides) -> (sequence, world cfg), cached per argument set."""
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.world import SequenceSpec, build_sequence

    cache = {}

    def make(weather="sunny", illumination="daylight", seed=11, **overrides):
        key = (weather, illumination, seed, repr(sorted(overrides.items())))  # lists (ranges) are not hashable
        if key not in cache:
            cfg = load_config("tiny", **overrides).world
            spec = SequenceSpec("training", "scene", 0, weather, illumination, seed, 1_700_000_000_000)
            cache[key] = (build_sequence(spec, cfg), cfg)
        return cache[key]

    return make
