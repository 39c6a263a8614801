"""The render-stage subcommands: ``synth``, ``dataset merge``, ``bench render`` and ``bench synth``."""

from __future__ import annotations

from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, add_ray_arguments, config_arguments, config_file, ray_options
from drivemrp.errors import DriveMRPError

DEFAULT_SYNTH_CONFIG = REPO_CONFIGS / "synth" / "default.yaml"


def load_synth_config(config_path: Path | None, overrides: list[str], *, num_samples: int | None = None,
                      workers: int | None = None, caption_llm: str | None = None, caption_model: str | None = None):
    from drivemrp.config import load_config
    from drivemrp.render.synth_config import SynthConfig

    path = config_file(config_path, DEFAULT_SYNTH_CONFIG)
    extra = []
    if num_samples is not None:
        extra.append(f"dataset.num_samples={num_samples}")
    if workers is not None:
        extra.append(f"workers={workers}")
    if caption_llm is not None:
        extra.append(f"caption_llm.url={caption_llm}")
    if caption_model is not None:
        extra.append(f"caption_llm.model={caption_model}")
    return load_config(SynthConfig, path, list(overrides) + extra)


def _source(args, config):
    from drivemrp.render.scene_sources import FolderSource, ProceduralSource

    kind, *rest = args.source
    if kind == "procedural" and not rest:
        return ProceduralSource(config.procedural, config.seed)
    if kind == "scenes" and len(rest) == 1:
        return FolderSource(rest[0], image_root=args.image_root)
    raise DriveMRPError(f"--source {' '.join(args.source)}: expected 'procedural' or 'scenes DIR'")


def _synth_config_of(args):
    return load_synth_config(args.config, args.overrides)


def _cmd_synth(args) -> int:
    if not args.print_config and args.ray is None:
        from drivemrp.render.synth_worker_modules import SYNTH_WORKER_MODULES
        from drivemrp.worker_processes import start_worker_server

        # The workers' imports (a few seconds) then run beside this process's own, not after them.
        start_worker_server(SYNTH_WORKER_MODULES)
    config = load_synth_config(args.config, args.overrides, num_samples=args.num_samples, workers=args.workers,
                               caption_llm=args.caption_llm, caption_model=args.caption_model)
    if args.print_config:
        import yaml

        from drivemrp.config import config_to_dict

        print(yaml.safe_dump(config_to_dict(config), sort_keys=False), end="")
        return 0
    from drivemrp.render.dataset_assembly import summary_lines
    from drivemrp.render.synth_job import run_synth

    devices = None
    if args.all_devices:
        import jax

        devices = jax.devices()
    summary = run_synth(config, args.out, _source(args, config), shard_index=args.shard_index,
                        num_shards=args.num_shards, progress=not args.no_progress, devices=devices,
                        ray=ray_options(args))
    for line in summary_lines(summary):
        print(line)
    where = "" if summary["complete"] else " (one shard: join the shards with 'drivemrp dataset merge')"
    print(f"dataset: {args.out}{where}; pictures of each label: {Path(args.out) / 'gallery.png'}")
    return 0 if summary["num_samples"] else 1


def _cmd_dataset_merge(args) -> int:
    from drivemrp.render.dataset_assembly import merge_datasets, summary_lines

    summary = merge_datasets(args.out, args.shards)
    for line in summary_lines(summary):
        print(line)
    print(f"merged {len(args.shards)} shard folders into {args.out}")
    return 0


def _cmd_dataset_audit(args) -> int:
    import json

    from drivemrp.eval.audit.report import TARGETS, run_audit

    if args.minutes <= 0 or args.size_px < 16 or (args.probe_steps is not None and args.probe_steps < 1):
        raise DriveMRPError(f"--minutes {args.minutes} / --size-px {args.size_px} / --probe-steps {args.probe_steps}: "
                            f"expected minutes > 0, a size of at least 16 px and at least 1 step")
    result = run_audit(args.dataset, args.out, minutes=args.minutes, views=tuple(args.views), size_px=args.size_px,
                       seed=args.seed, probe_steps=args.probe_steps)
    for key, value in result["summary"].items():
        target = TARGETS.get(key)
        shown = "n/a" if value is None else (f"{value:.3f}" if isinstance(value, float) else value)
        print(f"{key}: {shown}" + (f"  (target {target[0]} {target[1]})" if target else ""))
    print(f"report: {result['out']}/audit.md ({result['seconds']} s)")
    if args.json:
        print(json.dumps(result["summary"], sort_keys=True))
    return 0


def _cmd_bench_render(args) -> int:
    from drivemrp.render.render_bench import run_render_bench

    return run_render_bench(num_samples=args.num, as_json=args.json)


def _cmd_bench_synth(args) -> int:
    from drivemrp.render.render_bench import run_synth_bench

    config = load_synth_config(args.config, args.overrides, workers=args.workers)
    if args.ray is not None:
        from drivemrp.render.render_bench import run_synth_ray_bench

        return run_synth_ray_bench(config, num_samples=args.num, ray_options=ray_options(args), as_json=args.json)
    return run_synth_bench(config, num_samples=args.num, out_dir=args.out, as_json=args.json)


def add_commands(commands, bench_commands) -> None:
    synth = commands.add_parser(
        "synth", help="make a training dataset: scenes -> risk synthesis -> BEV + front view + captions",
        description="The main job. Draws scenes (procedural, or scene files), synthesizes and auto-labels risky "
                    "and safe trajectories, renders each sample as a BEV layout and a front view with the "
                    "trajectory coloured by speed, writes chain-of-thought captions and the dataset folder "
                    "(docs/reference/dataset-format.md): {train,val,test}/<id>/, {split}.jsonl for TRL, llamafactory/, metadata.json, "
                    "errors.jsonl and gallery.png. Resumable (rerun the same command) and shardable "
                    "(--shard-index/--num-shards, then 'drivemrp dataset merge'). Example: drivemrp synth "
                    "--out runs/dataset --num-samples 10000")
    synth.add_argument("--out", type=Path, required=True, help="dataset folder")
    synth.add_argument("--source", nargs="+", default=["procedural"], metavar="SOURCE",
                       help="'procedural' (default) or 'scenes DIR' (a folder of scene files)")
    synth.add_argument("--image-root", type=Path, default=None,
                       help="where camera image paths of scene files are relative to (default: the scene folder)")
    synth.add_argument("--num-samples", type=int, default=None, help="dataset size (config dataset.num_samples)")
    synth.add_argument("--workers", type=int, default=None, help="render processes (default: one per core)")
    synth.add_argument("--caption-llm", default=None, metavar="URL",
                       help="rewrite captions through this OpenAI-compatible endpoint (key from the environment "
                            "variable named by caption_llm.api_key_env)")
    synth.add_argument("--caption-model", default=None, help="model name for --caption-llm")
    synth.add_argument("--shard-index", type=int, default=0, help="this machine's share of the work units")
    synth.add_argument("--num-shards", type=int, default=1, help="machines sharing the run")
    synth.add_argument("--no-progress", action="store_true")
    synth.add_argument("--all-devices", action="store_true",
                       help="shard each simulator batch's scene axis over every local JAX device (GPUs)")
    synth.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    add_ray_arguments(synth)
    config_arguments(synth, DEFAULT_SYNTH_CONFIG, example="bev.width_px=512", loader=_synth_config_of)
    synth.set_defaults(handler=_cmd_synth)

    dataset = commands.add_parser("dataset", help="work with dataset folders")
    dataset_commands = dataset.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    merge = dataset_commands.add_parser(
        "merge", help="join the shard folders of one synth run",
        description="Sample folders are hard-linked where possible. The result is the same as one machine's run. "
                    "Example: drivemrp dataset merge --out runs/dataset runs/shard-0 runs/shard-1")
    merge.add_argument("shards", type=Path, nargs="+", help="shard output folders")
    merge.add_argument("--out", type=Path, required=True)
    merge.set_defaults(handler=_cmd_dataset_merge)
    audit = dataset_commands.add_parser(
        "audit", help="what a dataset teaches, measured: shortcut and pixel probes, picture and label statistics",
        description="(a) an ego-motion-only gradient-boosting probe (overall and on no_risk / collision / "
                    "illegal_lane_change, which need the scene); (b) a small CNN trained from scratch for --minutes "
                    "on the pictures; (c) BEV background share, path pixels, frame exits, palette separation; "
                    "(d) flag co-occurrence, sideways collisions, label mix per split. Writes audit.md, audit.json, "
                    "plots and example sheets. Example: drivemrp dataset audit runs/dataset --minutes 5 --json")
    audit.add_argument("dataset", type=Path, help="a dataset folder made by 'drivemrp synth'")
    audit.add_argument("--out", type=Path, default=None, help="report folder (default: DATASET/audit)")
    audit.add_argument("--minutes", type=float, default=5.0, help="pixel-probe training budget per view (CPU)")
    audit.add_argument("--probe-steps", type=int, default=None,
                       help="train the pixel probe for this many steps instead of --minutes (the same result on "
                            "any machine)")
    audit.add_argument("--views", nargs="+", choices=["bev", "front", "both"], default=["both"],
                       help="pictures the pixel probe sees (the last one is the headline figure)")
    audit.add_argument("--size-px", type=int, default=112, help="pixel-probe input size (square)")
    audit.add_argument("--seed", type=int, default=0)
    audit.add_argument("--json", action="store_true", help="print the headline figures as one JSON object last")
    audit.set_defaults(handler=_cmd_dataset_audit)

    bench_render = bench_commands.add_parser(
        "render", help="BEV images/s and front views/s, vs the same BEV drawn with matplotlib",
        description="Example: drivemrp bench render --num 200 --json")
    bench_render.add_argument("--num", type=int, default=200, help="samples to draw")
    bench_render.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    bench_render.set_defaults(handler=_cmd_bench_render)
    bench_synth = bench_commands.add_parser(
        "synth", help="whole samples/s end to end (both PNGs, JSON, caption on disk)",
        description="Runs 'synth' from procedural scenes into a temporary folder, and the baseline in the same "
                    "run: the same samples rendered in one process with no overlap of simulation and drawing. "
                    "Example: drivemrp bench synth --num 2000 --json")
    bench_synth.add_argument("--num", type=int, default=2000)
    bench_synth.add_argument("--workers", type=int, default=None)
    bench_synth.add_argument("--out", type=Path, default=None, help="keep the dataset here (default: temporary)")
    bench_synth.add_argument("--json", action="store_true")
    add_ray_arguments(bench_synth)   # --ray: local processes vs Ray tasks on the same run (overhead, same bytes)
    config_arguments(bench_synth, DEFAULT_SYNTH_CONFIG, example="bev.width_px=512", loader=_synth_config_of)
    bench_synth.set_defaults(handler=_cmd_bench_synth)
