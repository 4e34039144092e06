"""Fixtures of the synthetic-world tests: the session ``tiny_world`` (the lead's, from
tests/conftest.py, when it exists; else made here) and single scenes built in memory."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def world_root(request, tmp_path_factory):
    try:
        return request.getfixturevalue("tiny_world")
    except pytest.FixtureLookupError:
        from wild_drive.synth import make_world

        return make_world(tmp_path_factory.mktemp("tiny_world"), preset="tiny", seed=0)


@pytest.fixture(scope="session")
def scene_factory():
    """(weather, illumination, **world overrides) -> (sequence, world cfg), cached per argument set."""
    from wild_drive.synth.presets import load_config
    from wild_drive.synth.world import SequenceSpec, build_sequence

    cache = {}

    def make(weather="sunny", illumination="daylight", seed=11, **overrides):
        key = (weather, illumination, seed, tuple(sorted(overrides.items())))
        if key not in cache:
            cfg = load_config("tiny", **overrides).world
            spec = SequenceSpec("training", "scene", 0, weather, illumination, seed, 1_700_000_000_000)
            cache[key] = (build_sequence(spec, cfg), cfg)
        return cache[key]

    return make
