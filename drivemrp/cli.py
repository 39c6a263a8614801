"""The ``drivemrp`` command. Stage modules are imported only by the subcommand that needs them,
so ``drivemrp --help`` is fast and the JAX side never imports torch."""

from __future__ import annotations

import argparse
import sys

from drivemrp.cli_common import REPO_CONFIGS, config_arguments, config_file, print_config
from drivemrp.errors import DriveMRPError

CONFIG_KINDS = {
    "synth": ("drivemrp.render.synth_config", "SynthConfig", "synth/default.yaml"),
    "scenes": ("drivemrp.sim.sources.procedural.config", "ProceduralSceneConfig", "scenes/procedural.yaml"),
    "export": ("drivemrp.sim.sources.export_config", "SceneExportConfig", "scenes/export.yaml"),
    "sim": ("drivemrp.sim.synthesis.config", "SimulatorConfig", "sim.yaml"),
    "rules": ("drivemrp.sim.rules.config", "RulesConfig", "rules.yaml"),
    "score": ("drivemrp.sim.scoring.config", "ScoringConfig", "score.yaml"),
    "render": ("drivemrp.render.render_config", "RenderConfig", "render.yaml"),
    "review": ("drivemrp.review.review_config", "ReviewConfig", "review.yaml"),
    "train": ("drivemrp.vlm.train_config", "TrainConfig", "train/tiny_cpu.yaml"),
}


def _load_config_show(args):
    """(config, origins) of ``config show KIND``."""
    import importlib

    from drivemrp.config import load_config_with_origins

    module, name, default = CONFIG_KINDS[args.kind]
    cls = getattr(importlib.import_module(module), name)
    return load_config_with_origins(cls, config_file(args.config, REPO_CONFIGS / default), args.overrides)


def _cmd_config_show(args) -> int:
    from drivemrp.config import config_to_dict

    config, origins = _load_config_show(args)
    if not args.origins:
        return print_config(config)
    import json

    from drivemrp.run_contract import flat_items

    values = flat_items(config_to_dict(config))
    width = max(len(key) for key in values) + 2
    for key, value in values.items():
        print(f"{key + ':':<{width}}{json.dumps(value):<24}  # {origins.get(key, 'default')}")
    return 0


def _add_config_command(commands) -> None:
    config = commands.add_parser("config", help="show a resolved config (defaults + file + --set)")
    config_commands = config.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    config_show = config_commands.add_parser(
        "show", help="print the resolved config as YAML (or each value with where it came from)",
        description="A job's config composes the stage files (rules, sim, procedural scenes, render; see "
                    "'compose' in configs/synth/default.yaml), then the job file, then --set. Examples: "
                    "drivemrp config show rules --set collision_margin_m=0.5; drivemrp config show synth --origins")
    config_show.add_argument("kind", choices=list(CONFIG_KINDS),
                             help="which config (default file under configs/: " +
                                  ", ".join(f"{k} {v[2]}" for k, v in CONFIG_KINDS.items()) + ")")
    config_show.add_argument("--origins", action="store_true",
                             help="one line per value: dotted key, value, and the file or --set it came from")
    config_arguments(config_show, None, example="collision_margin_m=0.5 (with KIND rules)",
                     loader=_load_config_show)
    config_show.set_defaults(handler=_cmd_config_show)



def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drivemrp",
        description="DriveMRP: synthesize high-risk ego trajectories, render them for vision-language models, "
                    "fine-tune and evaluate motion-risk prediction. Flow: sim -> render -> vlm -> eval.")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    from drivemrp import cli_eval, cli_experiment, cli_export, cli_review, cli_score, cli_sim, cli_synth, cli_vlm

    cli_sim.add_commands(commands)
    cli_eval.add_commands(commands)
    _add_config_command(commands)
    bench = commands.add_parser("bench", help="measure throughput against a baseline in the same run")
    bench_commands = bench.add_subparsers(dest="bench_command", metavar="TARGET", required=True)
    cli_sim.add_scenes_bench(bench_commands)
    cli_eval.add_bench(bench_commands)
    cli_sim.add_sim_bench(bench_commands)
    cli_synth.add_commands(commands, bench_commands)
    cli_score.add_commands(commands, bench_commands)
    cli_review.add_commands(commands, bench_commands)
    cli_vlm.add_commands(commands, bench_commands)
    cli_experiment.add_commands(commands, bench_commands)
    cli_export.add_export_bench(bench_commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except DriveMRPError as exc:
        if args.debug:
            raise
        print(f"drivemrp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drivemrp: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `drivemrp config show ... | head`: the reader left, nothing is wrong
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
