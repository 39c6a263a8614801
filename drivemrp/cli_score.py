"""``drivemrp score`` (given trajectories -> every rule's verdict) and ``drivemrp bench score``."""

from __future__ import annotations

from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, config_file, set_argument

DEFAULT_SCORE_CONFIG = REPO_CONFIGS / "score.yaml"


def load_score_configs(args):
    """(simulator, rules, scoring) configs: ``--set rules.K=V`` and ``--set sim.K=V`` go to those files' configs,
    any other key to the scoring config."""
    from drivemrp.config import load_config
    from drivemrp.sim.scoring.config import ScoringConfig
    from drivemrp.sim.synthesis.config import load_simulator_configs

    overrides = list(args.overrides)
    stage = [o.removeprefix("sim.") for o in overrides if o.startswith("sim.")] + \
        [o for o in overrides if o.startswith("rules.")]
    own = [o for o in overrides if not o.startswith(("sim.", "rules."))]
    config, rules = load_simulator_configs(config_file(args.sim_config, REPO_CONFIGS / "sim.yaml"),
                                           config_file(args.rules_config, REPO_CONFIGS / "rules.yaml"), stage)
    scoring = load_config(ScoringConfig, config_file(args.config, DEFAULT_SCORE_CONFIG), own)
    return config, rules, scoring


def _cmd_score(args) -> int:
    from drivemrp.render.score_job import score_candidates

    config, rules, scoring = load_score_configs(args)
    synth_config = None
    if args.render is not None:
        from drivemrp.cli_synth import load_synth_config

        synth_config = load_synth_config(None, [f"rules.{o.removeprefix('rules.')}" for o in args.overrides
                                                if o.startswith("rules.")])
    summary = score_candidates(args.scenes, args.trajectories, args.out, logged=args.logged, frame=args.frame,
                               config=config, rules=rules, scoring=scoring, out_format=args.format,
                               render_dir=args.render, synth_config=synth_config, progress=not args.no_progress)
    print(summary.table())
    for line in summary.errors[:10]:
        print(line)
    if summary.num_errors > 10:
        print(f"... and {summary.num_errors - 10} more")
    print(f"{args.out}: {summary.num_scored} scored candidate(s)"
          + (f"; dataset for 'drivemrp predict' in {args.render}" if args.render and summary.num_scored else ""))
    return 0 if summary.num_scored or not summary.num_errors else 1


def _cmd_bench_score(args) -> int:
    import json

    from drivemrp.render.score_job_bench import job_lines, run_score_job_bench
    from drivemrp.sim.scoring.bench import run_score_bench

    report = run_score_bench(quick=args.quick)
    report["job"] = run_score_job_bench(quick=args.quick)
    for line in job_lines(report["job"]):
        print(line)
    if args.json:
        print(json.dumps(report))
    return 0


def add_commands(commands, bench_commands) -> None:
    score = commands.add_parser(
        "score", help="score given trajectories (a planner's candidates, or the logged drives) with every rule",
        description="Scores each candidate exactly as given: no polynomial refit, poses resampled onto the rules' "
                    "grid by a spline through them, kinematics by Savitzky-Golay derivatives (configs/score.yaml). "
                    "Writes one JSON record per candidate (label, every flag, a reason per flag, every rule value, "
                    "feasibility with reasons, the horizon scored) and prints a summary; a bad record is one "
                    "error line (file:line) and the rest is scored. Candidate files: docs/candidate-format.md. "
                    "Examples: drivemrp score --scenes runs/scenes --trajectories plans.jsonl --out scores.jsonl; "
                    "drivemrp score --scenes runs/av2-scenes --logged --out logged.jsonl --render runs/logged-set")
    score.add_argument("--scenes", type=Path, required=True, help="folder of scene files (*.npz)")
    which = score.add_mutually_exclusive_group(required=True)
    which.add_argument("--trajectories", type=Path, help="candidate file (.jsonl or .parquet)")
    which.add_argument("--logged", action="store_true", help="score every scene's logged future as driven")
    score.add_argument("--out", type=Path, required=True, help="records to write (JSONL, or Parquet with --format)")
    score.add_argument("--format", choices=["jsonl", "parquet"], default="jsonl")
    score.add_argument("--frame", choices=["ego", "global"], default="ego",
                       help="poses in each scene's ego frame at t0 (default) or in the source's global frame "
                            "(AV2 city, nuPlan UTM), converted with the scene's ego_pose_global")
    score.add_argument("--render", type=Path, default=None, metavar="OUT",
                       help="also write the scored candidates as a dataset folder (split test) for 'drivemrp predict'")
    score.add_argument("--config", type=Path, default=DEFAULT_SCORE_CONFIG,
                       help="scoring config (default: configs/score.yaml)")
    score.add_argument("--sim-config", type=Path, default=None, help="map indexes (default: configs/sim.yaml)")
    score.add_argument("--rules-config", type=Path, default=None, help="rule thresholds (default: configs/rules.yaml)")
    set_argument(score, "override a key: rules.KEY and sim.KEY go to those configs, others to the scoring config, "
                        "e.g. --set rules.collision_margin_m=0.5; repeatable", example="rules.collision_margin_m=0.5",
                 loader=load_score_configs)
    score.add_argument("--no-progress", action="store_true")
    score.set_defaults(handler=_cmd_score)

    bench = bench_commands.add_parser(
        "score", help="given candidates scored per second vs a per-trajectory shapely check",
        description="Candidates scored with every rule per second at 64 agents x 30 steps x 512 segments (the "
                    "'bench sim' setting), compile time apart, against a per-trajectory shapely check of the same "
                    "candidates in the same run; then the score command itself in a child process: its peak "
                    "memory on two candidate files four times apart (streamed: it should not grow) and on one "
                    "candidate of 100,000 poses. Example: drivemrp bench score --quick --json")
    bench.add_argument("--quick", action="store_true", help="small batches, baseline and files (a few minutes)")
    bench.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    bench.set_defaults(handler=_cmd_bench_score)
