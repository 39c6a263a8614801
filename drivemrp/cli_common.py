"""What every ``drivemrp`` subcommand module shares: the repository's configs folder and the ``--config`` /
``--set`` arguments with their default-file rule."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

def _configs_folder() -> Path:
    """The default configs: the clone's configs/ (editable installs), else the copy the wheel ships as package
    data (drivemrp/configs/ in site-packages)."""
    clone = Path(__file__).resolve().parent.parent / "configs"
    return clone if clone.is_dir() else Path(__file__).resolve().parent / "configs"


REPO_CONFIGS = _configs_folder()


def config_arguments(parser: argparse.ArgumentParser, default: Path | None, *, example: str,
                     loader: Callable[[argparse.Namespace], object]) -> None:
    """``--config`` and ``--set`` for a command whose config ``loader(args)`` resolves (the handler's own
    loading, so ``drivemrp`` can check a command line's ``--set`` keys without running it: see
    :func:`check_config_of`). ``example`` is a ``KEY=VALUE`` valid for this command, shown in its help."""
    shown = default.relative_to(REPO_CONFIGS.parent) if default else "built-in defaults"
    parser.add_argument("--config", type=Path, default=default, help=f"YAML config file (default: {shown})")
    set_argument(parser, f"override one config key, e.g. --set {example}; repeatable", example=example,
                 loader=loader)


def set_argument(parser: argparse.ArgumentParser, help_text: str, *, example: str,
                 loader: Callable[[argparse.Namespace], object]) -> None:
    """The ``--set KEY=VALUE`` argument alone, for a command that names its config files itself."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=help_text)
    parser.set_defaults(config_loader=loader, set_example=example)


def check_config_of(args: argparse.Namespace) -> object | None:
    """Resolve the config a parsed command line would run with (defaults, files, ``--set``), doing no work;
    raises ``ConfigError`` for an unknown key or a bad value. None for a command without a config."""
    loader = getattr(args, "config_loader", None)
    return None if loader is None else loader(args)


def positive_int(text: str) -> int:
    """An argparse type: a whole number of at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 1, got {text!r}")
    return value


def config_file(path: Path | None, default: Path) -> Path | None:
    """The config file to read: ``path``, else ``default``; None (the built-in defaults) when that is the
    repository's default file and it is absent, as in an installed, non-editable copy."""
    path = path or default
    return None if path == default and not path.exists() else path


def ray_options(args):
    """The ``--ray*`` arguments as RayOptions, or None without ``--ray`` (Ray is then never imported)."""
    if args.ray is None:
        return None
    from drivemrp.ray_tasks import RayOptions

    return RayOptions(address=args.ray or None, output=getattr(args, "ray_output", "shared"), cpus_per_unit=args.ray_cpus_per_unit,
                      gpus_per_unit=args.ray_gpus_per_unit)


def add_ray_arguments(parser, *, output_modes: bool = True) -> None:
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="run the work units as Ray tasks: no ADDRESS starts a local Ray, 'auto' joins the "
                             "running cluster, or HOST:PORT (pip install -e '.[ray]'); same output as without")
    if output_modes:
        parser.add_argument("--ray-output", choices=["shared", "driver"], default="shared",
                            help="shared: every node sees --out and writes its samples there; driver: samples "
                                 "come back to this process, which writes them (no shared file system)")
    parser.add_argument("--ray-cpus-per-unit", type=float, default=1.0, help="CPUs a unit task asks for")
    parser.add_argument("--ray-gpus-per-unit", type=float, default=0.0,
                        help="GPUs a unit task asks for (the JAX kernel then runs on the cluster's GPUs)")


def print_config(config) -> int:
    """Print a resolved config as YAML (``--print-config``, ``config show``); exit code 0."""
    import yaml

    from drivemrp.config import config_to_dict

    print(yaml.safe_dump(config_to_dict(config), sort_keys=False), end="")
    return 0
