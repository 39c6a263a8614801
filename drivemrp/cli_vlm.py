"""The VLM-stage subcommands: ``vlm tiny``, ``vlm merge``, ``train``, ``predict`` and ``bench train``."""

from __future__ import annotations

from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, config_arguments, config_file

DEFAULT_TRAIN_CONFIG = REPO_CONFIGS / "train" / "tiny_cpu.yaml"


def _cmd_vlm_tiny(args) -> int:
    from drivemrp.vlm.tiny_models import build_tiny_model

    path = build_tiny_model(args.arch, args.out, data_dir=args.data, seed=args.seed)
    print(f"tiny {args.arch} model with its processor in {path}")
    return 0


def _cmd_vlm_merge(args) -> int:
    from drivemrp.vlm.predict import merge_adapter

    path = merge_adapter(args.model, str(args.adapter), args.out)
    print(f"merged model in {path}")
    return 0


def _cmd_train(args) -> int:
    from drivemrp.vlm.train import load_train_config, train

    config = load_train_config(config_file(args.config, DEFAULT_TRAIN_CONFIG), args.overrides)
    summary = train(config)
    print(f"adapter: {summary['adapter']}; train loss {summary['train_loss']:.4f} after {summary['global_step']} "
          f"steps" + (f"; fallbacks: {'; '.join(summary['fallbacks'])}" if summary["fallbacks"] else ""))
    return 0


def _cmd_predict(args) -> int:
    from drivemrp.vlm.inputs import InputConfig
    from drivemrp.vlm.predict import predict_split

    inputs = InputConfig(bev=not args.no_bev, front_view=not args.no_front_view, trajectory=args.trajectory)
    summary = predict_split(args.model, str(args.data), args.split, args.out,
                            adapter=str(args.adapter) if args.adapter else None, inputs=inputs,
                            batch_size=args.batch_size, max_new_tokens=args.max_new_tokens, dtype=args.dtype,
                            max_samples=args.max_samples, progress=not args.no_progress)
    who = f"process {summary['rank']} of {summary['processes']}: " if summary["processes"] > 1 else ""
    print(f"{who}{summary['out']}: {summary['predicted']} predicted ({summary['samples_per_s']} samples/s), "
          f"{summary['already_done']} already there, {summary['total']} in the split")
    return 0


def _cmd_bench_train(args) -> int:
    if args.full_size:
        from drivemrp.machine import describe_machine, print_bench_report
        from drivemrp.vlm.full_size_bench import run_full_size_bench

        figures = [run_full_size_bench(batch_size=b, steps=args.steps) for b in args.batch_sizes]
        result = {"benchmark": "train-full-size", "machine": describe_machine(), "per_batch_size": figures}
        lines = [f"{f['model']} on {f['gpu']}: batch {f['batch_size']} x {f['tokens_per_sample']} tokens: "
                 f"{f['tokens_per_s']} tokens/s, {f['seconds_per_step']} s/step, peak {f['peak_memory_gib']} GiB"
                 for f in figures]
        return print_bench_report(result, lines, as_json=args.json)
    from drivemrp.vlm.train_bench import run_train_bench

    return run_train_bench(batch_sizes=args.batch_sizes, steps=args.steps, as_json=args.json)


def add_commands(commands, bench_commands) -> None:
    vlm = commands.add_parser("vlm", help="models for training: tiny offline models, adapter merging")
    vlm_commands = vlm.add_subparsers(dest="vlm_command", metavar="ACTION", required=True)
    tiny = vlm_commands.add_parser(
        "tiny", help="build a tiny random-initialised VLM with a real processor, offline",
        description="For tests, the quickstart and benches. qwen2_5_vl: Qwen2.5-VL's architecture at toy size with "
                    "Qwen's chat template; llava: CLIP + projector + Llama. The vocabulary is a small BPE trained "
                    "on the dataset's texts (--data) or a built-in corpus. Example: drivemrp vlm tiny --arch "
                    "qwen2_5_vl --data runs/dataset --out runs/tiny-qwen2_5_vl")
    tiny.add_argument("--arch", required=True, choices=["qwen2_5_vl", "llava"])
    tiny.add_argument("--out", type=Path, required=True)
    tiny.add_argument("--data", type=Path, default=None, help="dataset folder whose texts train the vocabulary")
    tiny.add_argument("--seed", type=int, default=0)
    tiny.set_defaults(handler=_cmd_vlm_tiny)
    merge = vlm_commands.add_parser(
        "merge", help="fold a LoRA adapter into its base model and save a plain model",
        description="Example: drivemrp vlm merge --model runs/tiny-qwen2_5_vl --adapter runs/train-tiny/adapter "
                    "--out runs/merged")
    merge.add_argument("--model", required=True, help="base model folder or hub id")
    merge.add_argument("--adapter", type=Path, required=True)
    merge.add_argument("--out", type=Path, required=True)
    merge.set_defaults(handler=_cmd_vlm_merge)

    train = commands.add_parser(
        "train", help="fine-tune a VLM on a dataset: TRL SFT + PEFT LoRA (single process; multi-GPU: see README)",
        description="Loss on the answer only, LoRA on the language model's linear layers (vision tower frozen), "
                    "eval loss on val, checkpoints with resume, TensorBoard logs in OUTPUT_DIR/runs. Multi-GPU: "
                    "accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train "
                    "--config ... Example: drivemrp train --config configs/train/tiny_cpu.yaml "
                    "--set data=runs/dataset")
    config_arguments(train, DEFAULT_TRAIN_CONFIG)
    train.set_defaults(handler=_cmd_train)

    predict = commands.add_parser(
        "predict", help="batched generation over a dataset split into a predictions JSONL (resumable)",
        description="Example: drivemrp predict --model runs/tiny-qwen2_5_vl --adapter runs/train-tiny/adapter "
                    "--data runs/dataset --split test --out runs/preds/tiny.jsonl")
    predict.add_argument("--model", required=True, help="base model folder or hub id")
    predict.add_argument("--adapter", type=Path, default=None, help="LoRA adapter folder (train's OUTPUT_DIR/adapter)")
    predict.add_argument("--data", type=Path, required=True)
    predict.add_argument("--split", default="test")
    predict.add_argument("--out", type=Path, required=True, help="predictions JSONL (appended to; resumable)")
    predict.add_argument("--batch-size", type=int, default=8)
    predict.add_argument("--max-new-tokens", type=int, default=256)
    predict.add_argument("--max-samples", type=int, default=None)
    predict.add_argument("--dtype", choices=["bf16", "fp16", "fp32"], default="fp32")
    predict.add_argument("--no-bev", action="store_true", help="as trained: without the BEV image")
    predict.add_argument("--no-front-view", action="store_true", help="as trained: without the front view")
    predict.add_argument("--trajectory", choices=["drawing", "waypoints"], default="drawing")
    predict.add_argument("--no-progress", action="store_true")
    predict.set_defaults(handler=_cmd_predict)

    bench_train = bench_commands.add_parser(
        "train", help="training samples/s, tokens/s and peak memory per batch size (tiny model, this machine)",
        description="Example: drivemrp bench train --json")
    bench_train.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 2, 4])
    bench_train.add_argument("--steps", type=int, default=10, help="timed steps per batch size")
    bench_train.add_argument("--full-size", action="store_true",
                             help="one GPU: a random model at Qwen2.5-VL-7B's dimensions, bf16, LoRA r=64")
    bench_train.add_argument("--json", action="store_true")
    bench_train.set_defaults(handler=_cmd_bench_train)
