"""What every ``drivemrp`` subcommand module shares: the repository's configs folder and the ``--config`` /
``--set`` arguments with their default-file rule."""

from __future__ import annotations

import argparse
from pathlib import Path

REPO_CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def config_arguments(parser: argparse.ArgumentParser, default: Path | None) -> None:
    shown = default.relative_to(REPO_CONFIGS.parent) if default else "built-in defaults"
    parser.add_argument("--config", type=Path, default=default, help=f"YAML config file (default: {shown})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one config key, e.g. --set layout.lanes_ego_direction=[2,3]; repeatable")


def config_file(path: Path | None, default: Path) -> Path | None:
    """The config file to read: ``path``, else ``default``; None (the built-in defaults) when that is the
    repository's default file and it is absent, as in an installed, non-editable copy."""
    path = path or default
    return None if path == default and not path.exists() else path
