"""``python -m wild_drive list [--plugins-dir DIR]``: every registry kind and its registered names."""

from __future__ import annotations

import argparse
import sys


def _list(plugins_dir: str | None) -> int:
    from wild_drive import registry
    from wild_drive.plugins import discover

    discover(plugins_dir)
    for kind in registry.kinds():
        print(f"{kind}: {', '.join(registry.names(kind))}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wild_drive", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    listing = commands.add_parser("list", help="print each component kind with its registered names")
    listing.add_argument(
        "--plugins-dir", default=None, help="plugin folder (default: $WILD_DRIVE_PLUGINS or ./plugins)"
    )
    args = parser.parse_args(argv)
    if args.command == "list":
        return _list(args.plugins_dir)
    return 2  # pragma: no cover - argparse rejects other commands


if __name__ == "__main__":
    sys.exit(main())
