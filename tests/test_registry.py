"""The plugin registry: register / build / names and its refusals."""

from __future__ import annotations

import pytest

from wild_drive import registry
from wild_drive.models.planners.base import Planner
from wild_drive.registry import RegistryError


class _Echo(Planner):
    def __init__(self, *, context_dim: int, width: int = 3, **kwargs) -> None:
        super().__init__(context_dim=context_dim, **kwargs)
        self.width = width


@pytest.fixture
def echo_planner():
    registry.register("planner", "test_echo")(_Echo)
    yield _Echo
    registry._clear_for_tests("planner", "test_echo")


def test_register_build_and_names(echo_planner):
    assert "test_echo" in registry.names("planner")
    assert registry.names("planner", "test_*") == ["test_echo"]
    built = registry.build("planner", {"name": "test_echo", "width": 7}, context_dim=16)
    assert isinstance(built, _Echo) and built.width == 7 and built.context_dim == 16
    assert built.registry_name == "test_echo"


def test_build_accepts_omegaconf(echo_planner):
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"planner": {"name": "test_echo", "width": "${w}"}, "w": 5})
    assert registry.build("planner", cfg.planner, context_dim=4).width == 5  # interpolations resolved


def test_duplicate_name_is_an_error(echo_planner):
    class Other(Planner):
        pass

    with pytest.raises(RegistryError, match="duplicate planner name 'test_echo'"):
        registry.register("planner", "test_echo")(Other)


def test_reregistering_the_same_class_is_harmless(echo_planner):
    assert registry.register("planner", "test_echo")(_Echo) is _Echo


def test_unknown_name_lists_known_names_and_closest_match(echo_planner):
    with pytest.raises(RegistryError) as error:
        registry.build("planner", {"name": "test_ecko"}, context_dim=4)
    message = str(error.value)
    assert "did you mean 'test_echo'" in message
    assert "registered planner names:" in message and "straight_line" in message


def test_wrong_base_class_is_refused():
    class NotAPlanner:
        pass

    with pytest.raises(RegistryError, match="must subclass wild_drive.models.planners.base.Planner"):
        registry.register("planner", "not_a_planner")(NotAPlanner)
    assert "not_a_planner" not in registry.names("planner")


def test_unknown_kind_and_clashing_arguments(echo_planner):
    with pytest.raises(RegistryError, match="unknown component kind 'planer'"):
        registry.names("planer")
    with pytest.raises(RegistryError, match="given by both the config and the caller"):
        registry.build("planner", {"name": "test_echo", "context_dim": 3}, context_dim=4)
    with pytest.raises(RegistryError, match="no 'name' key"):
        registry.build("planner", {"width": 3}, context_dim=4)


def test_add_kind():
    registry.add_kind("test_kind", "wild_drive.models.planners.base:Planner")
    try:
        registry.register("test_kind", "echo")(_Echo)
        assert registry.names("test_kind") == ["echo"]
    finally:
        registry.KINDS.pop("test_kind")
        registry._ENTRIES.pop("test_kind")
