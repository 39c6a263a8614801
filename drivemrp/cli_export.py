"""``drivemrp scenes export``: real datasets on disk (nuPlan, Argoverse 2, CommonRoad) -> scene files, and
``bench export``."""

from __future__ import annotations

import os
from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, add_ray_arguments, config_arguments, config_file, ray_options

DEFAULT_EXPORT_CONFIG = REPO_CONFIGS / "scenes" / "export.yaml"
EXIT_SOMETHING_SKIPPED = 3


def _export_config_of(args):
    from drivemrp.config import load_config
    from drivemrp.sim.sources.export_config import SceneExportConfig

    overrides = list(args.overrides) + ([f"commonroad_ego={args.ego}"] if getattr(args, "ego", None) else [])
    return load_config(SceneExportConfig, config_file(args.config, DEFAULT_EXPORT_CONFIG), overrides)


def _cmd_export(args) -> int:
    from drivemrp.errors import DriveMRPError
    from drivemrp.sim.sources.export_summary import summary_lines

    config = _export_config_of(args)
    if args.ego and args.source != "commonroad":
        raise DriveMRPError(f"--ego is for --source commonroad (the {args.source} logs record their own ego)")
    if args.source == "commonroad":
        from drivemrp.sim.sources.commonroad.export import export_commonroad

        if not args.data_root:
            raise DriveMRPError("--source commonroad needs --data-root (a folder of CommonRoad .xml scenarios)")
        summary = export_commonroad(args.data_root, args.out, config, workers=args.workers,
                                    progress=not args.no_progress, ray=ray_options(args))
    elif args.source == "av2":
        from drivemrp.sim.sources.av2.export import export_av2

        if not args.data_root:
            raise DriveMRPError("--source av2 needs --data-root (a folder of AV2 log or scenario folders)")
        summary = export_av2(args.data_root, args.out, config, workers=args.workers, progress=not args.no_progress,
                             ray=ray_options(args))
    else:
        from drivemrp.sim.sources.nuplan.export_job import export_nuplan

        data_root = args.data_root or os.environ.get("NUPLAN_DATA_ROOT")
        maps_root = args.maps_root or os.environ.get("NUPLAN_MAPS_ROOT")
        if not data_root or not maps_root:
            raise DriveMRPError("give --data-root and --maps-root (or set NUPLAN_DATA_ROOT / NUPLAN_MAPS_ROOT)")
        summary = export_nuplan(data_root, maps_root, args.out, config, workers=args.workers, ray=ray_options(args),
                                progress=not args.no_progress)
    for line in summary_lines(summary):
        print(line)
    skipped = summary["failed"] or summary["skipped_scenes"] or summary["by_status"].get("empty")
    if skipped:
        print(f"something was skipped (see {Path(args.out) / 'errors.jsonl'} and export_summary.json): exit code "
              f"{EXIT_SOMETHING_SKIPPED}")
    return EXIT_SOMETHING_SKIPPED if skipped else 0


def _cmd_bench_export(args) -> int:
    from drivemrp.errors import DriveMRPError

    if args.source == "commonroad":
        from drivemrp.sim.sources.commonroad.export_bench import run_commonroad_export_bench

        if not args.data_root:
            raise DriveMRPError("bench export --source commonroad needs --data-root (a folder of .xml scenarios)")
        return run_commonroad_export_bench(args.data_root, as_json=args.json)
    from drivemrp.sim.sources.nuplan.export_bench import run_export_bench

    return run_export_bench(as_json=args.json)


def add_export_bench(bench_commands) -> None:
    bench = bench_commands.add_parser(
        "export", help="scene export scenes/s per core (nuPlan from a warm log, or CommonRoad files), vs brute-force "
                       "map queries",
        description="nuPlan (default): a synthetic log in nuPlan's format (60 s, 33 tracked objects) and a "
                    "1,501-road map. --source commonroad --data-root DIR: every CommonRoad file under DIR, every car "
                    "as the ego, reading included. Example: drivemrp bench export --json; drivemrp bench export "
                    "--source commonroad --data-root data/commonroad")
    bench.add_argument("--source", choices=["nuplan", "commonroad"], default="nuplan")
    bench.add_argument("--data-root", type=Path, default=None, help="commonroad: a folder of .xml scenarios")
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(handler=_cmd_bench_export)


def add_export_command(scene_commands) -> None:
    export = scene_commands.add_parser(
        "export", help="turn a real dataset on disk (nuPlan log DBs + GeoPackage maps, AV2 sensor logs or "
                       "motion-forecasting scenarios) into scene files",
        description="One scene every anchor_every_s seconds of each log with 2 s of history and 3 s of agent "
                    "futures, the map within map_radius_m, the CAM_F0 camera and its image path, all in the ego "
                    "frame at t0. Parallel over logs, resumable (finished logs are kept), one bad log is logged "
                    "and skipped; exit code 3 when anything was skipped. Example: drivemrp scenes export --source "
                    "nuplan --data-root /data/sets/nuplan --maps-root /data/sets/nuplan/maps --out runs/nuplan-scenes "
                    "--set locations=[las_vegas] --set require_camera=true; drivemrp scenes export --source commonroad "
                    "--data-root data/commonroad --ego all --out runs/commonroad-scenes")
    export.add_argument("--source", choices=["nuplan", "av2", "commonroad"], required=True)
    export.add_argument("--data-root", default=None, help="nuPlan: the data root (default: $NUPLAN_DATA_ROOT); "
                                                          "av2: a folder of sensor / scenario-mining log folders "
                                                          "and motion-forecasting scenario folders; "
                                                          "commonroad: a folder of .xml scenarios (or one file)")
    export.add_argument("--ego", choices=["longest", "all"], default=None,
                        help="commonroad: build the scenes around the recorded vehicle observed longest (default, "
                             "config commonroad_ego) or around every vehicle in turn")
    export.add_argument("--maps-root", default=None, help="nuPlan: the maps root (default: $NUPLAN_MAPS_ROOT)")
    export.add_argument("--out", type=Path, required=True, help="folder of scene files")
    export.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    # Export reads the logs where they lie and writes its scene files into --out: both on every node.
    add_ray_arguments(export, output_modes=False)
    export.add_argument("--no-progress", action="store_true")
    config_arguments(export, DEFAULT_EXPORT_CONFIG, example="locations=[las_vegas]", loader=_export_config_of)
    export.set_defaults(handler=_cmd_export)
