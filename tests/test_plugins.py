"""Plugin discovery: the plugins/ folder, entry points, broken plugins, plugin configs."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from wild_drive import plugins, registry
from wild_drive.plugins import PluginImportError

REPO = Path(__file__).resolve().parents[1]


def _write_plugin(folder: Path, name: str, body: str) -> None:
    package = folder / name
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(textwrap.dedent(body))


PLANNER_PLUGIN = """
    import torch
    from wild_drive.models.planners.base import Planner
    from wild_drive.registry import register

    @register("planner", "{name}")
    class Zero(Planner):
        def forward(self, context):
            b = context.shape[0]
            return {{"trajs": context.new_zeros(b, 1, len(self.horizons), 2), "logits": context.new_zeros(b, 1)}}
"""


def test_example_plugin_is_discovered_and_trains():
    assert "straight_line" in registry.names("planner")
    planner = registry.build("planner", {"name": "straight_line"}, context_dim=8)
    context = torch.randn(16, 8)
    target = torch.stack([torch.zeros(16, 4), 2.0 * torch.tensor([1.0, 2.0, 5.0, 10.0]).expand(16, 4)], dim=-1)
    mask = torch.ones(16, 4, dtype=torch.bool)
    optimiser = torch.optim.Adam(planner.parameters(), lr=0.05)
    first = planner.loss(planner(context), target, mask).item()
    for _ in range(200):
        optimiser.zero_grad()
        loss = planner.loss(planner(context), target, mask)
        loss.backward()
        optimiser.step()
    assert loss.item() < 0.05 * first  # it learns "2 m/s straight ahead"
    assert planner(context)["trajs"].shape == (16, 1, 4, 2)


def test_folder_plugin_is_discovered(tmp_path):
    _write_plugin(tmp_path, "zero_planner", PLANNER_PLUGIN.format(name="test_folder_zero"))
    try:
        plugins.discover(tmp_path)
        assert "test_folder_zero" in registry.names("planner")
    finally:
        plugins._configured_dir = None
        registry._clear_for_tests("planner", "test_folder_zero")


def test_broken_plugin_error_names_it(tmp_path):
    _write_plugin(tmp_path, "broken_thing", "import not_a_real_module_xyz\n")
    try:
        with pytest.raises(
            PluginImportError, match=r"plugin 'broken_thing' .*ModuleNotFoundError.*not_a_real_module_xyz"
        ):
            plugins.discover(tmp_path)
    finally:
        plugins._configured_dir = None


def test_entry_point_plugin_is_discovered(tmp_path, monkeypatch):
    module_dir = tmp_path / "site"
    (module_dir / "ep_plugin_pkg").mkdir(parents=True)
    (module_dir / "ep_plugin_pkg" / "__init__.py").write_text(
        textwrap.dedent(PLANNER_PLUGIN.format(name="test_ep_zero"))
    )
    monkeypatch.syspath_prepend(str(module_dir))
    entry = importlib.metadata.EntryPoint(name="ep_zero", value="ep_plugin_pkg", group=plugins.ENTRY_POINT_GROUP)
    monkeypatch.setattr(plugins, "_entry_points", lambda: [entry])
    try:
        plugins.discover()
        assert "test_ep_zero" in registry.names("planner")
    finally:
        registry._clear_for_tests("planner", "test_ep_zero")


def test_broken_entry_point_error_names_it(monkeypatch):
    entry = importlib.metadata.EntryPoint(
        name="ghost", value="ghost_pkg_does_not_exist", group=plugins.ENTRY_POINT_GROUP
    )
    monkeypatch.setattr(plugins, "_entry_points", lambda: [entry])
    with pytest.raises(PluginImportError, match="entry-point plugin 'ghost'"):
        plugins.discover()


def test_plugin_configs_are_selectable_through_hydra(tmp_path):
    """A plugin's own conf/ tree composes with the project's, through the real entry point."""
    _write_plugin(tmp_path, "zero_planner", PLANNER_PLUGIN.format(name="test_cfg_zero"))
    conf = tmp_path / "zero_planner" / "conf" / "planner"
    conf.mkdir(parents=True)
    (conf / "zero.yaml").write_text("name: test_cfg_zero\n")
    env = {**__import__("os").environ, "WILD_DRIVE_PLUGINS": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-m", "wild_drive.train", "planner=zero", "--cfg", "job"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        check=True,
    ).stdout
    assert "name: test_cfg_zero" in out
    listing = subprocess.run(
        [sys.executable, "-m", "wild_drive", "list"], capture_output=True, text=True, env=env, cwd=tmp_path, check=True
    ).stdout
    assert any(line.startswith("planner:") and "test_cfg_zero" in line for line in listing.splitlines())
