"""``drivemrp scenes ...`` (make, inspect, check and export scene files), ``drivemrp simulate`` and the
simulator's benches (``bench scenes``, ``bench sim``)."""

from __future__ import annotations

import sys
from pathlib import Path

from drivemrp.cli_common import (REPO_CONFIGS, add_ray_arguments, config_arguments, config_file, positive_int,
                                  print_config, ray_options)
from drivemrp.errors import DriveMRPError

DEFAULT_SCENES_CONFIG = REPO_CONFIGS / "scenes" / "procedural.yaml"


def _load_scenes_config(args):
    from drivemrp.config import load_config
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig

    return load_config(ProceduralSceneConfig, config_file(args.config, DEFAULT_SCENES_CONFIG), args.overrides)


def _cmd_scenes_generate(args) -> int:
    config = _load_scenes_config(args)
    if args.print_config:
        return print_config(config)
    from drivemrp.sim.sources.procedural.generation_job import generate_scene_files

    summary = generate_scene_files(config, num_scenes=args.num, seed=args.seed, out_dir=args.out,
                                   workers=args.workers, shard_index=args.shard_index, num_shards=args.num_shards,
                                   progress=not args.no_progress, ray=ray_options(args))
    if not summary.files_written and not summary.files_resumed:
        from drivemrp.sim.sources.procedural.generation_job import file_scene_ranges

        files = len(file_scene_ranges(args.num, config.scenes_per_file))
        print(f"shard {args.shard_index} of {args.num_shards} has no scene file to write: {args.num} scenes make "
              f"{files} file(s) of scenes_per_file={config.scenes_per_file}, and shards take whole files; "
              f"use --set scenes_per_file={max(1, args.num // args.num_shards)} to spread them over the shards")
        return 1
    failed = f"; {summary.scenes_failed} failed (see errors.jsonl)" if summary.scenes_failed else ""
    print(f"wrote {summary.scenes_written} scenes in {summary.files_written} files to {args.out} "
          f"({summary.scenes_per_s:.0f} scenes/s); {summary.files_resumed} finished files kept{failed}")
    if summary.layouts:
        print("layouts: " + ", ".join(f"{name} {count}" for name, count in sorted(summary.layouts.items())))
    return 0


def _cmd_scenes_show(args) -> int:
    from drivemrp.render.scene_preview import render_scene_preview
    from drivemrp.sim.scene.files import read_scene_shard

    shard = read_scene_shard(args.file)
    scene, meta = shard.scene_at_file_index(args.index)  # as stored; a negative index is an error
    image = render_scene_preview(scene, meta, size_px=args.size, metres_per_pixel=args.metres_per_pixel)
    out = args.out or Path(args.file).with_suffix(f".{args.index}.png")
    _write_png(out, image)
    print(f"{out}: preview of {meta.scene_id} ({meta.scenario_type})")
    return 0


def _write_png(path: Path, image) -> None:
    import cv2

    from drivemrp.atomic_io import atomic_write_bytes

    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise DriveMRPError(f"{path}: PNG encoding failed")
    try:
        atomic_write_bytes(path, encoded.tobytes())
    except OSError as exc:
        raise DriveMRPError(f"{path}: cannot write the image ({exc.strerror or exc})") from None


def _cmd_scenes_gallery(args) -> int:
    from drivemrp.render.scene_preview import render_gallery
    from drivemrp.sim.scene.files import read_scene_shard

    picked: dict[str, list] = {}
    for path in _scene_paths(args.paths):
        shard = read_scene_shard(path)
        for index, meta in enumerate(shard.metas):
            kind = picked.setdefault(meta.scenario_type, [])
            if len(kind) < args.per_type:
                kind.append(shard.scene(index))
    items = [item for kind in sorted(picked) for item in picked[kind]]
    _write_png(args.out, render_gallery(items, columns=args.columns))
    print(f"{args.out}: {len(items)} scenes ({', '.join(sorted(picked))})")
    return 0


def _scene_paths(paths: list[Path]) -> list[Path]:
    from drivemrp.sim.scene.files import list_scene_files

    files: list[Path] = []
    for path in paths:
        files.extend(list_scene_files(path) if path.is_dir() else [path])
    if not files:
        raise DriveMRPError(f"{', '.join(map(str, paths))}: no scene files (*.npz)")
    return files


def _cmd_scenes_validate(args) -> int:
    from drivemrp.sim.scene.files import read_scene_shard

    from drivemrp.sim.scene.files import scene_ids_of_files

    total, bad, bad_scenes = 0, 0, 0
    paths = _scene_paths(args.paths)
    try:   # ids shared between files; an unreadable file is reported once, by its reader below
        scene_ids_of_files(paths, skip_unreadable=True)
    except DriveMRPError as exc:
        bad += 1
        print(f"invalid: {exc}", file=sys.stderr)
    for path in paths:
        try:
            shard = read_scene_shard(path)
        except DriveMRPError as exc:
            bad += 1
            print(f"invalid: {exc}", file=sys.stderr)
            continue
        total += len(shard)
        for entry in shard.skipped:
            bad_scenes += 1
            print(f"invalid: {path}: scene {entry['index']} ({entry['scene_id']!r}): {entry['reason']}",
                  file=sys.stderr)
    print(f"{total} valid scenes; {bad_scenes} invalid scenes; {bad} invalid files")
    return 1 if bad or bad_scenes else 0


def _cmd_scenes_stats(args) -> int:
    from drivemrp.sim.scene.model import concatenate_scenes
    from drivemrp.sim.scene.files import read_scene_shard
    from drivemrp.sim.scene.stats import folder_stats

    shards = [read_scene_shard(path) for path in _scene_paths(args.paths)]
    batch = concatenate_scenes([shard.scenes for shard in shards])
    types = [meta.scenario_type for shard in shards for meta in shard.metas]
    for line in folder_stats(batch, types).lines():
        print(line)
    return 0


# config show KIND: the config class and its default file (module, class name, file under configs/).
def _cmd_bench_scenes(args) -> int:
    from drivemrp.sim.sources.procedural.bench import run_scene_bench

    return run_scene_bench(_load_scenes_config(args), num_scenes=args.num, workers=args.workers,
                           as_json=args.json)


def _load_simulate_configs(args):
    from drivemrp.sim.synthesis.config import load_simulator_configs

    return load_simulator_configs(config_file(args.config, REPO_CONFIGS / "sim.yaml"),
                                  config_file(args.rules, REPO_CONFIGS / "rules.yaml"), args.overrides)


def _cmd_simulate(args) -> int:
    from drivemrp.sim.synthesis.simulate_job import exit_code, simulate_folder, summary_lines

    config, rules = _load_simulate_configs(args)
    devices = None
    if args.all_devices:
        import jax

        devices = jax.devices()
    stats = simulate_folder(args.scenes, args.out, config, rules, seed=args.seed,
                            scenes_per_batch=args.scenes_per_batch, devices=devices, progress=not args.no_progress)
    for line in summary_lines(stats):
        print(line)
    return exit_code(stats)


def _cmd_bench_sim(args) -> int:
    from drivemrp.sim.synthesis.bench import run_sim_bench

    return run_sim_bench(quick=args.quick, as_json=args.json, scene_counts=args.scenes)


def _add_scenes_commands(commands) -> None:
    scenes = commands.add_parser("scenes", help="make, inspect and check scene files (the simulator's input)",
                                 description="Scene files: padded arrays + masks in the ego frame at t0 "
                                             "(docs/scene-format.md).")
    scene_commands = scenes.add_subparsers(dest="scenes_command", metavar="ACTION", required=True)

    generate = scene_commands.add_parser(
        "generate", help="write built-in procedural scenes as scene files",
        description="Generate deterministic procedural scenes (straight, curved, intersection, merge layouts) "
                    "into scene files of config 'scenes_per_file' scenes each. Resumable: a rerun skips "
                    "finished files. Example: drivemrp scenes generate --num 1000 --seed 0 --out runs/scenes")
    generate.add_argument("--num", type=int, required=True, help="number of scenes")
    generate.add_argument("--seed", type=int, default=0, help="stream seed; scene i depends only on (seed, i)")
    generate.add_argument("--out", type=Path, required=True, help="output folder")
    generate.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    generate.add_argument("--shard-index", type=int, default=0, help="this machine's share of the files")
    add_ray_arguments(generate)
    generate.add_argument("--num-shards", type=int, default=1, help="machines sharing the run")
    generate.add_argument("--no-progress", action="store_true", help="no progress bar")
    generate.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    config_arguments(generate, DEFAULT_SCENES_CONFIG, example="layout.lanes_ego_direction=[2,3]",
                     loader=_load_scenes_config)
    generate.set_defaults(handler=_cmd_scenes_generate)

    show = scene_commands.add_parser("show", help="draw a top-down preview PNG of one scene",
                                     description="Example: drivemrp scenes show runs/scenes/scenes-00000.npz "
                                                 "--index 3 --out preview.png")
    show.add_argument("file", type=Path, help="scene file (.npz)")
    show.add_argument("--index", type=int, default=0, help="scene index within the file")
    show.add_argument("--out", type=Path, default=None, help="PNG path (default: beside the file)")
    show.add_argument("--size", type=int, default=800, help="image size in pixels")
    show.add_argument("--metres-per-pixel", type=float, default=0.15)
    show.set_defaults(handler=_cmd_scenes_show)

    gallery = scene_commands.add_parser("gallery", help="draw a grid of previews, a few per scenario type",
                                        description="Example: drivemrp scenes gallery runs/scenes --out gallery.png")
    gallery.add_argument("paths", type=Path, nargs="+", help="scene files or folders")
    gallery.add_argument("--out", type=Path, required=True, help="PNG path")
    gallery.add_argument("--per-type", type=int, default=2, help="scenes per scenario type")
    gallery.add_argument("--columns", type=int, default=4)
    gallery.set_defaults(handler=_cmd_scenes_gallery)

    validate = scene_commands.add_parser("validate", help="check scene files against the scene contract",
                                         description="Example: drivemrp scenes validate runs/scenes")
    validate.add_argument("paths", type=Path, nargs="+", help="scene files or folders")
    validate.set_defaults(handler=_cmd_scenes_validate)

    stats = scene_commands.add_parser("stats", help="counts and a diversity statistic of scene files",
                                      description="Example: drivemrp scenes stats runs/scenes")
    stats.add_argument("paths", type=Path, nargs="+", help="scene files or folders")
    stats.set_defaults(handler=_cmd_scenes_stats)
    from drivemrp import cli_export

    cli_export.add_export_command(scene_commands)


def _add_simulate_command(commands) -> None:
    simulate = commands.add_parser(
        "simulate", help="synthesize and auto-label risk trajectories for scene files",
        description="For every scene, K candidates per risk category are solved as Frenet polynomials, "
                    "rule-checked (collision, abnormal acceleration/deceleration, illegal lane change) and kept "
                    "where the rules confirm the intent. Writes synth-<file>.npz per scene file and "
                    "synth_stats.json; resumable. Example: drivemrp simulate --scenes runs/scenes --out runs/synth "
                    "--set rules.collision_margin_m=0.5")
    simulate.add_argument("--scenes", type=Path, required=True, help="folder of scene files")
    simulate.add_argument("--out", type=Path, required=True, help="output folder")
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--scenes-per-batch", type=int, default=32, help="scenes per compiled call")
    simulate.add_argument("--all-devices", action="store_true", help="shard the scene axis over every local device")
    simulate.add_argument("--no-progress", action="store_true")
    simulate.add_argument("--rules", type=Path, default=REPO_CONFIGS / "rules.yaml", help="rule thresholds")
    config_arguments(simulate, REPO_CONFIGS / "sim.yaml", example="rules.collision_margin_m=0.5",
                     loader=_load_simulate_configs)
    simulate.set_defaults(handler=_cmd_simulate)


def add_scenes_bench(bench_commands) -> None:
    bench_scenes = bench_commands.add_parser(
        "scenes", help="procedural scenes/s: one process vs the parallel job writing files",
        description="Times scene generation in one process (the baseline) and the full 'scenes generate' job "
                    "with all workers writing files. Example: drivemrp bench scenes --num 2000 --json")
    bench_scenes.add_argument("--num", type=int, default=2000, help="scenes per measurement")
    bench_scenes.add_argument("--workers", type=int, default=None)
    bench_scenes.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    config_arguments(bench_scenes, DEFAULT_SCENES_CONFIG, example="layout.lanes_ego_direction=[2,3]",
                     loader=_load_scenes_config)
    bench_scenes.set_defaults(handler=_cmd_bench_scenes)


def add_sim_bench(bench_commands) -> None:
    bench_sim = bench_commands.add_parser(
        "sim", help="synthesis kernel candidates/s vs NumPy and shapely baselines",
        description="Candidates solved and fully rule-checked per second at 64 agents x 30 steps x 512 segments, "
                    "for several batch sizes, compile time apart, with a brute-force NumPy and a per-trajectory "
                    "shapely baseline on the same trajectories. Example: drivemrp bench sim --quick --json")
    bench_sim.add_argument("--quick", action="store_true", help="two batch sizes, small baselines (< 30 s)")
    bench_sim.add_argument("--scenes", type=positive_int, nargs="+", metavar="N",
                           help="batch sizes in scenes of 640 candidates (default 2 8 25 100; a GPU is busy only "
                                "from a few hundred); on a GPU the same kernel is also timed on the host CPU")
    bench_sim.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    bench_sim.set_defaults(handler=_cmd_bench_sim)


def add_commands(commands) -> None:
    """``scenes ...`` and ``simulate``."""
    _add_scenes_commands(commands)
    _add_simulate_command(commands)
