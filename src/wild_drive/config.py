"""Where the Hydra config tree is, for a source checkout and for an installed wheel."""

from __future__ import annotations

from pathlib import Path


def config_dir() -> str:
    """Absolute path of the ``conf/`` tree.

    A source checkout (editable install) uses the repository's top-level ``conf/``; a wheel carries
    the same tree as ``wild_drive/conf`` (``force-include`` in ``pyproject.toml``).
    """
    from wild_drive.config_schema import register

    register()  # the typed schemas the tree's group files extend (conf/data/orc2p.yaml)
    package = Path(__file__).resolve().parent
    for candidate in (package / "conf", package.parents[1] / "conf"):
        if (candidate / "train.yaml").is_file():
            return str(candidate)
    raise FileNotFoundError(
        f"wild_drive's config tree was not found next to {package} (looked for conf/train.yaml); "
        "reinstall the package (pip install -e . from the repository)"
    )
