"""Fingerprints of output folders: what made them, so that a step reuses an output only when it would write the same.

A fingerprint is plain JSON, written as ``<folder>/fingerprint.json`` before a step writes anything else there:

    {"step": "build", "config": {...the resolved options that shape the output...},
     "code": "source <digest of the package's code and configs>", "inputs": {"root": "<digest of the input's own fingerprint>", ...}}

``claim(folder, fingerprint)`` is the one policy every step follows: an absent or empty folder is new (the
fingerprint is written); a folder with the same fingerprint is this step's own, complete or interrupted; a folder
with another fingerprint, or with files and no fingerprint, is refused with the keys that differ (``StaleOutputError``)
unless the command said ``overwrite`` (the step then removes what it wrote before). ``code`` digests the package's
sources and configs (:func:`code_revision`), so an uncommitted edit counts and a docs-only commit does not.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

FILE = "fingerprint.json"


class StaleOutputError(RuntimeError):
    """An output folder holds what another configuration, code revision or input made (or what nothing recorded)."""


@lru_cache(maxsize=1)
def code_revision() -> str:
    """A digest of the code that makes outputs: every ``.py`` file of the package and every ``.yaml`` of its config
    tree, by path and content. Uncommitted edits change it; the README, the docs and the tests do not."""
    from wild_drive.config import config_dir

    package = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for root, pattern in ((package, "*.py"), (Path(config_dir()), "*.yaml")):
        for path in sorted(root.rglob(pattern)):
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
    return f"source {h.hexdigest()[:16]}"


def make(step: str, config: Mapping[str, Any], inputs: Mapping[str, str | None] | None = None) -> dict[str, Any]:
    """The fingerprint of ``step`` run with ``config`` (plain data) on ``inputs`` (name -> :func:`input_digest`)."""
    return json.loads(
        json.dumps({"step": step, "config": dict(config), "code": code_revision(), "inputs": dict(inputs or {})})
    )  # plain JSON: tuples become lists, as when read back


def digest(fingerprint: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()[:16]


def read(folder: str | Path) -> dict[str, Any] | None:
    path = Path(folder) / FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StaleOutputError(
            f"{path}: unreadable fingerprint ({exc}); delete the folder or pass overwrite=true"
        ) from None
    if not isinstance(data, dict):
        raise StaleOutputError(f"{path}: a fingerprint is a JSON object, got {type(data).__name__}")
    return data


def write(folder: str | Path, fingerprint: Mapping[str, Any]) -> None:
    from wild_drive.atomic import write_json

    write_json(Path(folder) / FILE, dict(fingerprint))


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def input_digest(path: str | Path | None) -> str | None:
    """What an input is, in 16 hex digits: a folder's own fingerprint, else its files' names and sizes; a file's
    SHA-256; None when there is nothing at ``path``."""
    if path in (None, ""):
        return None
    path = Path(path)
    if path.is_file():
        return _file_sha256(path)
    if not path.is_dir():
        return None
    own = read(path)
    if own is not None:
        return digest(own)
    listing = sorted((str(p.relative_to(path)), p.stat().st_size) for p in path.rglob("*") if p.is_file())
    return hashlib.sha256(json.dumps(listing).encode()).hexdigest()[:16]


def _flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flatten(item, f"{prefix}{key}."))
        return out if out else {prefix.rstrip("."): {}}
    return {prefix.rstrip("."): value}


def differences(old: Mapping[str, Any], new: Mapping[str, Any], limit: int = 8) -> list[str]:
    """``key: old -> new`` for each dotted key whose value differs (at most ``limit``, then a count)."""
    a, b = _flatten(old), _flatten(new)
    keys = sorted(
        (k for k in a.keys() | b.keys() if a.get(k, "<absent>") != b.get(k, "<absent>")),
        key=lambda k: (not k.endswith(".name"), k),
    )  # a component's name says more than its arguments
    lines = [f"{k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}" for k in keys[:limit]]
    if len(keys) > limit:
        lines.append(f"... and {len(keys) - limit} more")
    return lines


def claim(
    folder: str | Path,
    fingerprint: Mapping[str, Any],
    *,
    what: str,
    overwrite: bool = False,
    clean: Callable[[Path], None] | None = None,
    owned: Callable[[Path], bool] | None = None,
    hint: str = "pass overwrite=true to replace it",
) -> bool:
    """Make ``folder`` the output of ``fingerprint``; True when it already was (the step may reuse what is there).

    Refuses (``StaleOutputError``) a folder made by another fingerprint, with the keys that differ, or one holding
    files but no fingerprint; with ``overwrite`` it calls ``clean(folder)`` instead and claims the folder. ``owned``
    says which entries the step writes (default: any): others (a Hydra log folder, a README) neither count nor go."""
    folder = Path(folder)
    have = read(folder)
    if have is not None and have == dict(fingerprint):
        return True
    occupied = folder.is_dir() and any(p.name != FILE and (owned is None or owned(p)) for p in folder.iterdir())
    if occupied and not overwrite:
        if have is None:
            raise StaleOutputError(
                f"{folder} holds files but no {FILE}: not {what} of this version, or written before "
                f"fingerprints; {hint}, or use another folder"
            )
        diff = "; ".join(differences(have, fingerprint))
        raise StaleOutputError(f"{folder} holds {what} made otherwise ({diff}); {hint}, or use another folder")
    if occupied and clean is not None:
        clean(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write(folder, fingerprint)
    return False
