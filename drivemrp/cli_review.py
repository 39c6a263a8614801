"""``drivemrp review serve|stats|export|import`` (the human review stage) and ``drivemrp bench review``."""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, config_arguments, config_file
from drivemrp.errors import DriveMRPError

DEFAULT_REVIEW_CONFIG = REPO_CONFIGS / "review.yaml"
TOKEN_ENV = "DRIVEMRP_REVIEW_TOKEN"


def _review_config_of(args):
    from drivemrp.config import load_config
    from drivemrp.review.review_config import ReviewConfig

    return load_config(ReviewConfig, config_file(args.config, DEFAULT_REVIEW_CONFIG), args.overrides)


def _session(args, progress: bool = True, *, exclusive: bool = False):
    """``exclusive``: this command writes decisions (serve, import); a second such command on the same store
    is refused, since each would act on its own view of the log."""
    from drivemrp.review.session import ReviewSession

    config = _review_config_of(args)
    return ReviewSession(args.dataset, config, db_path=args.db, progress=progress, exclusive=exclusive)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _cmd_serve(args) -> int:
    import uvicorn

    from drivemrp.review.session import check_reviewer
    from drivemrp.review.web_app import create_app

    if not 1 <= args.port <= 65535:
        raise DriveMRPError(f"--port {args.port}: expected a TCP port, 1-65535")
    token = None
    if args.token:
        token = os.environ.get(args.token_env, "")
        if not (token.isascii() and token.isprintable()) or any(c.isspace() for c in token):
            raise DriveMRPError(f"--token: the secret in {args.token_env} must be printable ASCII without spaces "
                                f"(it travels in a header and a cookie)")
        if len(token) < 16:
            raise DriveMRPError(f"--token: set the environment variable {args.token_env} to a secret of at least 16 "
                                f"characters (it is read from the environment, never from the command line)")
    elif not _is_loopback(args.host):
        raise DriveMRPError(f"--host {args.host}: serving beyond this machine needs --token (the secret in "
                            f"{args.token_env})")
    if args.reviewer:
        check_reviewer(args.reviewer)
    session = _session(args, exclusive=True)
    app = create_app(session, token=token, default_reviewer=args.reviewer or "",
                     served_host=args.host)
    shown = "localhost" if _is_loopback(args.host) else args.host
    print(f"reviewing {session.data_dir} ({len(session.index)} samples, {session.queue.num_doubt} in doubt; "
          f"state in {session.store.path})")
    print(f"open http://{shown}:{args.port}/" + ("?token=<the token>" if token else "") + "  (Ctrl+C stops)",
          flush=True)
    try:
        uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    finally:
        session.close()
    return 0


def _cmd_stats(args) -> int:
    from drivemrp.review.review_stats import review_statistics, statistics_lines

    session = _session(args)
    try:
        stats = review_statistics(session)
    finally:
        session.close()
    print(json.dumps(stats, indent=2, sort_keys=True) if args.json else "\n".join(statistics_lines(stats)))
    return 0


def _cmd_export(args) -> int:
    from drivemrp.review.reviewed_export import check_export_folder

    check_export_folder(Path(args.out), Path(args.dataset))   # before the dataset is indexed
    session = _session(args)
    try:
        if args.format == "label-studio":
            from drivemrp.review.label_studio import export_label_studio

            prefix = args.image_url_prefix if args.image_url_prefix is not None else \
                f"/data/local-files/?d={session.data_dir.name}/"
            summary = export_label_studio(session, args.out, image_url_prefix=prefix)
            print(f"{summary['tasks']} Label Studio task(s) in {summary['tasks_file']}; labeling config "
                  f"{summary['config_file']}")
            return 0
        from drivemrp.review.reviewed_export import export_reviewed

        summary = export_reviewed(session, args.out)
    finally:
        session.close()
    for key, value in summary.items():
        print(f"{key}: {value}")
    print(f"reviewed dataset: {args.out} (train / predict / eval take it as any dataset)")
    return 0


def _cmd_import(args) -> int:
    from drivemrp.review.label_studio import import_label_studio

    session = _session(args, exclusive=True)
    try:
        counts = import_label_studio(session, args.file)
    finally:
        session.close()
    for line in counts.pop("problems")[:20]:
        print(line)
    print(", ".join(f"{key} {value}" for key, value in counts.items()))
    return 0 if counts["imported"] or not counts["refused"] else 1


def _cmd_bench_review(args) -> int:
    from drivemrp.review.review_bench import run_review_bench

    return run_review_bench(samples=args.samples, data=args.data, quick=args.quick, as_json=args.json)


def _dataset_arguments(parser) -> None:
    parser.add_argument("dataset", type=Path, help="the dataset folder (drivemrp synth / score --render wrote it)")
    parser.add_argument("--db", type=Path, default=None,
                        help="the review state (default: DATASET/review.sqlite)")
    config_arguments(parser, DEFAULT_REVIEW_CONFIG, example="double_review_share=0.2", loader=_review_config_of)


def add_commands(commands, bench_commands) -> None:
    review = commands.add_parser(
        "review", help="human review of a dataset: accept, reject, relabel (web app), stats, export",
        description="The human-in-the-loop stage: people review the machine labels in a local web app; every "
                    "decision is an append-only event in DATASET/review.sqlite; the export writes the reviewed "
                    "dataset in the same layout. Example: drivemrp review serve runs/quickstart/dataset "
                    "--reviewer alice, then drivemrp review export runs/quickstart/dataset --out runs/reviewed")
    actions = review.add_subparsers(dest="action", required=True, metavar="ACTION")

    serve = actions.add_parser(
        "serve", help="serve the review page and its HTTP API (127.0.0.1 by default)",
        description="Serves the review page (BEV and front view, caption, label, flags, rule values beside their "
                    "thresholds; keys a accept, r reject, 1-5 relabel, e edit caption, u undo, s skip, j/k "
                    "next/previous) and the HTTP API of docs/review-api.md. The queue shows samples in doubt "
                    "first (configs/review.yaml). Example: drivemrp review serve runs/ds --reviewer alice")
    _dataset_arguments(serve)
    serve.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    serve.add_argument("--host", default="127.0.0.1",
                       help="address to bind (default 127.0.0.1; any other needs --token)")
    serve.add_argument("--token", action="store_true",
                       help=f"require a token on every request, read from the environment ({TOKEN_ENV})")
    serve.add_argument("--token-env", default=TOKEN_ENV, help=f"the variable holding the token (default {TOKEN_ENV})")
    serve.add_argument("--reviewer", default=None, help="the reviewer name the page starts with")
    serve.set_defaults(handler=_cmd_serve)

    stats = actions.add_parser("stats", help="print the review statistics (counts, reasons, relabels, kappa)",
                               description="Example: drivemrp review stats runs/ds")
    _dataset_arguments(stats)
    stats.add_argument("--json", action="store_true", help="print the statistics as JSON")
    stats.set_defaults(handler=_cmd_stats)

    export = actions.add_parser(
        "export", help="write the reviewed dataset (same layout), or Label Studio tasks",
        description="--format dataset (default): a new dataset folder without the rejected samples, relabelled "
                    "samples with the human label and a caption that says it, metadata.json with the review "
                    "statistics. --format label-studio: tasks JSON and labeling config XML for the same review. "
                    "Example: drivemrp review export runs/ds --out runs/ds-reviewed")
    _dataset_arguments(export)
    export.add_argument("--out", type=Path, required=True, help="output folder (new, or empty)")
    export.add_argument("--format", choices=["dataset", "label-studio"], default="dataset")
    export.add_argument("--image-url-prefix", default=None,
                        help="label-studio: prefix of the image URLs (default: Label Studio's local files, "
                             "/data/local-files/?d=<dataset folder name>/)")
    export.set_defaults(handler=_cmd_export)

    imports = actions.add_parser(
        "import", help="read a Label Studio JSON export back into the review state",
        description="Example: drivemrp review import runs/ds --format label-studio export.json")
    _dataset_arguments(imports)
    imports.add_argument("--format", choices=["label-studio"], required=True)
    imports.add_argument("file", type=Path, help="Label Studio's JSON export")
    imports.set_defaults(handler=_cmd_import)

    bench = bench_commands.add_parser(
        "review", help="review API latency (next + sample, decision) and queue build time",
        description="Serves a 10,000-sample dataset on loopback and times GET next + sample and POST decision "
                    "over HTTP (p50/p95), beside the server's floor (GET /api/health) in the same run; builds "
                    "the doubt-first queue for 100,000 samples against a plain Python sort. Example: "
                    "drivemrp bench review --json")
    bench.add_argument("--samples", type=int, default=10000, help="dataset size for the API timing")
    bench.add_argument("--data", type=Path, default=None,
                       help="time this dataset (a copy's review.sqlite is used; default: a clone of a small "
                            "synthesized one to --samples)")
    bench.add_argument("--quick", action="store_true", help="fewer requests (< 1 min)")
    bench.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    bench.set_defaults(handler=_cmd_bench_review)
