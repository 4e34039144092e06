"""Plugin discovery: built-ins, the ``plugins/`` folder and the ``wild_drive.plugins`` entry points.

Order and rules:

1. Built-ins are imported explicitly from ``BUILTIN_MODULES`` (no scanning of our own package).
2. Every module under the plugins folder is imported: ``plugins/<name>.py`` or ``plugins/<name>/``
   (a package with ``__init__.py``). The folder is, in order of precedence, the ``plugins_dir``
   argument, ``$WILD_DRIVE_PLUGINS`` (``os.pathsep``-separated list) or ``plugins/`` in the
   repository that holds this package (a source checkout), then ``./plugins`` in the working directory.
3. Every entry point of the group ``wild_drive.plugins`` is loaded.

A plugin that fails to import raises :class:`PluginImportError` naming it and the cause; nothing is
skipped silently. A plugin may carry Hydra configs in ``<plugin>/conf/<group>/<option>.yaml``; they
are put on Hydra's search path by ``hydra_plugins.wild_drive_searchpath`` (see ``plugin_config_dirs``).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.metadata
import importlib.util
import os
import sys
from pathlib import Path

ENTRY_POINT_GROUP = "wild_drive.plugins"
PLUGIN_PACKAGE = "wild_drive_plugins"  # the namespace folder plugins are imported under

# Every built-in component module, imported explicitly: a module listed here registers its entries.
BUILTIN_MODULES: list[str] = []

_discovered: set[str] = set()
_configured_dir: Path | None = None  # set by discover(plugins_dir=...) and used by later calls


class PluginImportError(ImportError):
    """A plugin (folder module or entry point) could not be imported."""


def register_builtin_module(module: str) -> None:
    """Add a built-in module to import during discovery (used by ``wild_drive.builtins``)."""
    if module not in BUILTIN_MODULES:
        BUILTIN_MODULES.append(module)


def repository_root() -> Path | None:
    """The source checkout holding this package (``<root>/src/wild_drive``), if any."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "pyproject.toml").is_file() and (root / "src" / "wild_drive").is_dir() else None


def plugin_dirs(plugins_dir: str | os.PathLike | None = None) -> list[Path]:
    """The plugin folders that exist, most specific first, without duplicates."""
    plugins_dir = plugins_dir if plugins_dir is not None else _configured_dir
    if plugins_dir is not None:
        candidates = [Path(plugins_dir)]
    elif os.environ.get("WILD_DRIVE_PLUGINS"):
        candidates = [Path(p) for p in os.environ["WILD_DRIVE_PLUGINS"].split(os.pathsep) if p]
    else:
        root = repository_root()
        candidates = ([root / "plugins"] if root else []) + [Path.cwd() / "plugins"]
    seen: list[Path] = []
    for path in candidates:
        resolved = path.expanduser().resolve()
        if resolved.is_dir() and resolved not in seen:
            seen.append(resolved)
    return seen


def plugin_modules(folder: Path) -> list[tuple[str, Path]]:
    """``(name, file)`` of each plugin module in ``folder``: ``x.py`` files and ``x/__init__.py`` packages."""
    found = []
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith(("_", ".")):
            continue
        if entry.is_file() and entry.suffix == ".py":
            found.append((entry.stem, entry))
        elif entry.is_dir() and (entry / "__init__.py").is_file():
            found.append((entry.name, entry / "__init__.py"))
    return found


def plugin_config_dirs(plugins_dir: str | os.PathLike | None = None) -> list[str]:
    """Hydra search-path entries (``file://`` / ``pkg://``) of every plugin that carries a ``conf/``."""
    dirs = []
    for folder in plugin_dirs(plugins_dir):
        for _, file in plugin_modules(folder):
            conf = file.parent / "conf" if file.name == "__init__.py" else None
            if conf is not None and conf.is_dir():
                dirs.append(f"file://{conf}")
    for ep in _entry_points():  # an installed plugin package may ship <package>/conf/
        try:
            spec = importlib.util.find_spec(ep.module)
        except ImportError:
            continue  # discover() reports the import failure with the plugin's name
        for location in (spec.submodule_search_locations or []) if spec else []:
            if (Path(location) / "conf").is_dir():
                dirs.append(f"file://{Path(location) / 'conf'}")
    return dirs


def _entry_points() -> list[importlib.metadata.EntryPoint]:
    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def _import_builtin(module: str) -> None:
    importlib.import_module(module)


def _import_folder_plugin(name: str, file: Path) -> None:
    module_name = f"{PLUGIN_PACKAGE}.{name}"
    if module_name in sys.modules:
        return
    if PLUGIN_PACKAGE not in sys.modules:
        namespace = importlib.util.module_from_spec(
            importlib.machinery.ModuleSpec(PLUGIN_PACKAGE, None, is_package=True)
        )
        namespace.__path__ = []  # type: ignore[attr-defined]
        sys.modules[PLUGIN_PACKAGE] = namespace
    locations = [str(file.parent)] if file.name == "__init__.py" else None
    spec = importlib.util.spec_from_file_location(module_name, file, submodule_search_locations=locations)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as error:
        del sys.modules[module_name]
        raise PluginImportError(
            f"plugin {name!r} ({file}) failed to import: {type(error).__name__}: {error}"
        ) from error


def discover(plugins_dir: str | os.PathLike | None = None, *, force: bool = False) -> None:
    """Import built-ins, folder plugins and entry-point plugins (each source once per process).

    A ``plugins_dir`` given here becomes the folder for every later call in this process.
    """
    global _configured_dir
    import wild_drive.builtins  # noqa: F401  (fills BUILTIN_MODULES)

    if plugins_dir is not None:
        _configured_dir = Path(plugins_dir)

    for module in list(BUILTIN_MODULES):
        key = f"builtin:{module}"
        if key not in _discovered or force:
            _import_builtin(module)
            _discovered.add(key)
    for folder in plugin_dirs(plugins_dir):
        for name, file in plugin_modules(folder):
            key = f"folder:{file}"
            if key in _discovered and not force:
                continue
            _import_folder_plugin(name, file)
            _discovered.add(key)
    for ep in _entry_points():
        key = f"entry_point:{ep.name}={ep.value}"
        if key in _discovered and not force:
            continue
        try:
            ep.load()
        except Exception as error:
            raise PluginImportError(
                f"entry-point plugin {ep.name!r} ({ep.value}, group {ENTRY_POINT_GROUP}) failed to import: "
                f"{type(error).__name__}: {error}"
            ) from error
        _discovered.add(key)
