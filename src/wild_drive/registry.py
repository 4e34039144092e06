"""Component registries, one per kind, in the spirit of timm's ``register_model`` / ``create_model``.

    @register("planner", "gru")
    class GRUPlanner(Planner): ...

    planner = build("planner", {"name": "gru", "num_modes": 6}, context_dim=896)
    names("planner")  # ['covernet', 'gru', ...]

Each kind names its base class as an import path, so this module stays free of torch; a class is
checked against that base when it registers. ``build`` and ``names`` first run plugin discovery
(``wild_drive.plugins.discover``), so a name never silently depends on an import having happened.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Mapping
from typing import Any

# kind -> "module:Class" of the base class every registered entry must subclass.
KINDS: dict[str, str] = {
    "camera_encoder": "wild_drive.models.encoders.base:CameraEncoder",
    "lidar_encoder": "wild_drive.models.encoders.base:LidarEncoder",
    "bridge": "wild_drive.models.bridges.base:Bridge",
    "llm": "wild_drive.models.llm.base:LLMBackbone",
    "planner": "wild_drive.models.planners.base:Planner",
    "slot_head": "wild_drive.models.heads.base:SlotHead",
    "freespace_head": "wild_drive.models.heads.freespace:FreespaceHead",
    "obstacle_head": "wild_drive.models.heads.obstacle:ObstacleHead",
    "corruption": "wild_drive.data.corruptions.base:Corruption",
    "annotator": "wild_drive.data.annotators.base:Annotator",
}

_ENTRIES: dict[str, dict[str, type]] = {kind: {} for kind in KINDS}


class RegistryError(LookupError):
    """A registry lookup or registration that cannot be honoured; the message says why."""


def add_kind(kind: str, base: str) -> None:
    """Declare a new component kind whose entries must subclass ``base`` ("module:Class")."""
    if kind in KINDS and KINDS[kind] != base:
        raise RegistryError(f"kind {kind!r} already exists with base {KINDS[kind]}")
    KINDS[kind] = base
    _ENTRIES.setdefault(kind, {})


def kinds() -> list[str]:
    return list(KINDS)


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise RegistryError(f"unknown component kind {kind!r}; kinds are: {', '.join(KINDS)}")


def base_class(kind: str) -> type:
    _check_kind(kind)
    module_name, _, class_name = KINDS[kind].partition(":")
    return getattr(importlib.import_module(module_name), class_name)


def register(kind: str, name: str) -> Callable[[type], type]:
    """Class decorator adding ``cls`` to ``kind`` under ``name``.

    Refuses a name already taken (by another class) and a class that does not subclass the kind's
    base class. Re-registering the very same class object is a no-op, so re-importing is harmless.
    """
    _check_kind(kind)

    def decorator(cls: type) -> type:
        base = base_class(kind)
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise RegistryError(
                f"cannot register {cls!r} as {kind} {name!r}: it must subclass {base.__module__}.{base.__qualname__}"
            )
        existing = _ENTRIES[kind].get(name)
        if existing is not None and existing is not cls:
            if (existing.__module__, existing.__qualname__) != (cls.__module__, cls.__qualname__):
                raise RegistryError(
                    f"duplicate {kind} name {name!r}: already registered by "
                    f"{existing.__module__}.{existing.__qualname__}, now by {cls.__module__}.{cls.__qualname__}"
                )
        _ENTRIES[kind][name] = cls
        cls.registry_name = name
        return cls

    return decorator


def names(kind: str, pattern: str | None = None) -> list[str]:
    """Sorted names registered for ``kind`` (optionally filtered by an fnmatch ``pattern``)."""
    import fnmatch

    from wild_drive.plugins import discover

    _check_kind(kind)
    discover()
    found = sorted(_ENTRIES[kind])
    return [n for n in found if pattern is None or fnmatch.fnmatch(n, pattern)]


def get(kind: str, name: str) -> type:
    """The class registered as ``name``; an unknown name lists the known ones and the closest match."""
    from wild_drive.plugins import discover

    _check_kind(kind)
    discover()
    try:
        return _ENTRIES[kind][name]
    except KeyError:
        known = sorted(_ENTRIES[kind])
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.4)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise RegistryError(
            f"unknown {kind} {name!r}{hint} registered {kind} names: {', '.join(known) or '(none)'}"
        ) from None


def build(kind: str, cfg: Mapping[str, Any] | Any, **extra: Any) -> Any:
    """Instantiate the entry ``cfg["name"]`` of ``kind`` with the rest of ``cfg`` as keyword arguments.

    ``extra`` holds arguments the caller derives at run time (``context_dim``, ``d_llm``, ...); they
    override nothing silently: a key present in both is an error.
    """
    params = _to_dict(cfg)
    if "name" not in params:
        raise RegistryError(f"{kind} config has no 'name' key: {params}")
    name = params.pop("name")
    clash = sorted(set(params) & set(extra))
    if clash:
        raise RegistryError(f"{kind} {name!r}: arguments {clash} are given by both the config and the caller")
    cls = get(kind, name)
    return cls(**params, **extra)


def _to_dict(cfg: Any) -> dict[str, Any]:
    if isinstance(cfg, str):
        return {"name": cfg}
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return dict(OmegaConf.to_container(cfg, resolve=True))  # type: ignore[arg-type]
    except ImportError:  # omegaconf is a dependency, but keep the registry usable without it
        pass
    return dict(cfg)


def _clear_for_tests(kind: str, name: str) -> None:
    """Remove one entry (tests only)."""
    _ENTRIES[kind].pop(name, None)
