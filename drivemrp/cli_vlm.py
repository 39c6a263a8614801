"""The VLM-stage subcommands: ``vlm tiny``, ``vlm merge``, ``train``, ``predict`` and ``bench train``."""

from __future__ import annotations

from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, config_arguments, config_file

DEFAULT_TRAIN_CONFIG = REPO_CONFIGS / "train" / "tiny_cpu.yaml"
DEFAULT_GRPO_CONFIG = REPO_CONFIGS / "train" / "tiny_grpo_cpu.yaml"


def _cmd_vlm_tiny(args) -> int:
    from drivemrp.vlm.tiny_models import build_tiny_model

    path = build_tiny_model(args.arch, args.out, data_dir=args.data, seed=args.seed, max_pixels=args.max_pixels,
                            dims=args.dims)
    print(f"tiny {args.arch} model with its processor in {path}")
    return 0


def _cmd_vlm_merge(args) -> int:
    from drivemrp.vlm.predict import merge_adapter

    path = merge_adapter(args.model, str(args.adapter), args.out)
    print(f"merged model in {path}")
    return 0


def load_train_config_of(args):
    from drivemrp.vlm.train import load_train_config

    method = getattr(args, "method", None)
    default = DEFAULT_GRPO_CONFIG if method == "grpo" else DEFAULT_TRAIN_CONFIG
    path = default if method == "grpo" and args.config == DEFAULT_TRAIN_CONFIG else args.config
    overrides = [*([f"method={method}"] if method else []), *args.overrides]
    return load_train_config(config_file(path, default), overrides)


def _cmd_train(args) -> int:
    from drivemrp.vlm.train import outcome_line, train

    print(outcome_line(train(load_train_config_of(args))))
    return 0


def _cmd_predict(args) -> int:
    from drivemrp.errors import DriveMRPError
    from drivemrp.vlm.inputs import InputConfig

    inputs = InputConfig(bev=not args.no_bev, front_view=not args.no_front_view, trajectory=args.trajectory,
                         front_view_projection=not args.no_front_view_projection)
    if args.endpoint is not None:   # an empty --endpoint is a mistake, not a request for the local model
        if args.adapter:
            raise DriveMRPError("--adapter with --endpoint: a served model carries its own weights; serve the "
                                "merged model ('drivemrp vlm merge') or let the server load the LoRA")
        if args.cut_repeats:
            raise DriveMRPError("--cut-repeats with --endpoint: it applies to local models only; score a served "
                                "model's answers as it wrote them")
        from drivemrp.vlm.endpoint_predict import predict_with_endpoint

        summary = predict_with_endpoint(args.endpoint, args.model, str(args.data), args.split, args.out,
                                        inputs=inputs, api_key_env=args.api_key_env, concurrency=args.concurrency,
                                        timeout_s=args.timeout_s, max_retries=args.max_retries,
                                        max_new_tokens=args.max_new_tokens, max_samples=args.max_samples,
                                        progress=not args.no_progress)
        print(f"{summary['out']}: {summary['predicted']} predicted by {args.model} at {args.endpoint} "
              f"({summary['samples_per_s']} samples/s, {summary['retries']} retries), {summary['already_done']} "
              f"already there, {summary['total']} in the split")
        if summary["failed"]:
            print(f"drivemrp: {summary['failed']} sample(s) failed after retries: {summary['errors']} (run the "
                  f"same command again to ask for them)")
            return 3
        return 0
    from drivemrp.vlm.predict import predict_split

    summary = predict_split(args.model, str(args.data), args.split, args.out,
                            adapter=str(args.adapter) if args.adapter else None, inputs=inputs,
                            batch_size=args.batch_size, max_new_tokens=args.max_new_tokens, dtype=args.dtype,
                            max_samples=args.max_samples, progress=not args.no_progress,
                            label_completion=not args.no_label_completion, cut_repeats=args.cut_repeats)
    who = f"process {summary['rank']} of {summary['processes']}: " if summary["processes"] > 1 else ""
    cut = f"{summary['cut_at_repeat']} cut at a repeated sentence, " if args.cut_repeats else ""
    print(f"{who}{summary['out']}: {summary['predicted']} predicted ({summary['samples_per_s']} samples/s; "
          f"{cut}{summary['label_completed']} completed with the most likely label sentence), "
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


def _cmd_bench_learnability(args) -> int:
    from drivemrp.experiments.learnability_bench import run_learnability_bench

    common = dict(
        as_json=args.json, out_dir=args.out, minutes=30.0 if args.minutes is None and args.steps is None else args.minutes,
        steps=args.steps, data=args.data, num_samples=args.num_samples,
        arch=args.arch, config_path=config_file(args.config, DEFAULT_TRAIN_CONFIG), overrides=args.overrides,
        curve_points=args.curve_points, max_test_samples=args.max_test_samples, seed=args.seed,
        workers=args.workers, use_bertscore=not args.no_bertscore, schedule=args.schedule, dims=args.dims)
    if args.method == "sft":
        return run_learnability_bench(**common)
    from drivemrp.experiments.grpo_learnability import run_sft_grpo_bench

    return run_sft_grpo_bench(**common, grpo_share=args.grpo_share,
                              grpo_config_path=config_file(args.grpo_config, DEFAULT_GRPO_CONFIG),
                              grpo_overrides=args.grpo_overrides)


def _add_vlm_commands(commands) -> None:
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
    tiny.add_argument("--dims", choices=["tiny", "tiny_wide", "qwen2_5_vl_7b"], default="tiny",
                      help="qwen2_5_vl: tiny_wide doubles the decoder (128) and the vision tower (64) widths "
                           "(807k weights instead of 285k); qwen2_5_vl_7b builds random weights at Qwen2.5-VL-7B's "
                           "dimensions (about 16 GiB in bf16; GPU checks, scripts/gpu_check.sh)")
    tiny.add_argument("--max-pixels", type=int, default=None,
                      help="qwen2_5_vl: pixels per image at most (default 114688 = 256 x 448: 144 tokens per image)")
    tiny.set_defaults(handler=_cmd_vlm_tiny)
    merge = vlm_commands.add_parser(
        "merge", help="fold a LoRA adapter into its base model and save a plain model",
        description="Example: drivemrp vlm merge --model runs/tiny-qwen2_5_vl --adapter runs/train-tiny/adapter "
                    "--out runs/merged")
    merge.add_argument("--model", required=True, help="base model folder or hub id")
    merge.add_argument("--adapter", type=Path, required=True)
    merge.add_argument("--out", type=Path, required=True)
    merge.set_defaults(handler=_cmd_vlm_merge)


def _add_train_command(commands) -> None:
    train = commands.add_parser(
        "train", help="fine-tune a VLM on a dataset: TRL SFT, LoRA / LoRA + vision / full (multi-GPU: docs/training.md)",
        description="Loss on the answer only; mode lora (LoRA on the language model's linear layers, vision "
                    "tower frozen; the paper's), lora_vision (plus the vision tower and projector trained fully) or "
                    "full (every weight; the tiny config's); image_min_pixels / image_max_pixels saved with the "
                    "result; eval loss on val, checkpoints with resume, TensorBoard logs in OUTPUT_DIR/runs. Multi-GPU: "
                    "accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train "
                    "--config ... --method grpo: reinforcement from the rules (TRL GRPO) starting from an SFT "
                    "model, rewarded by the label, the fact precision and recall of the answer and its format "
                    "(default config configs/train/tiny_grpo_cpu.yaml). Example: drivemrp train --config "
                    "configs/train/tiny_cpu.yaml --set data=runs/dataset")
    config_arguments(train, DEFAULT_TRAIN_CONFIG, example="optim.max_steps=600", loader=load_train_config_of)
    train.add_argument("--method", choices=["sft", "grpo"], default=None,
                       help="sft (supervised on the captions) or grpo (rewarded by the rules); default: the config's "
                            "'method' (sft)")
    train.set_defaults(handler=_cmd_train)


def _add_predict_command(commands) -> None:
    predict = commands.add_parser(
        "predict", help="batched generation over a dataset split into a predictions JSONL (resumable)",
        description="A local model (folder or hub id, optionally with a LoRA adapter), or with --endpoint any "
                    "OpenAI-compatible chat-completions server (vLLM, SGLang, LMDeploy, TGI, a hosted API): each "
                    "sample's images as data URLs and the dataset's prompt, greedy; retries with backoff on 429 / "
                    "5xx / timeouts; the key from the environment variable --api-key-env, sent as a bearer token "
                    "and never written. Both resumable (ids already in --out are skipped). Exit code 3: some "
                    "samples failed after retries (listed in OUT.errors.jsonl). Examples: drivemrp predict --model "
                    "runs/tiny-qwen2_5_vl --adapter runs/train-tiny/adapter --data runs/dataset --split test --out "
                    "runs/preds/tiny.jsonl; drivemrp predict --endpoint http://127.0.0.1:8000/v1 --model "
                    "Qwen/Qwen2.5-VL-7B-Instruct --data runs/dataset --out runs/preds/qwen7b-zero-shot.jsonl")
    predict.add_argument("--model", required=True,
                         help="base model folder or hub id; with --endpoint, the served model's name")
    predict.add_argument("--endpoint", default=None, metavar="URL",
                         help="an OpenAI-compatible server's base URL (e.g. http://127.0.0.1:8000/v1)")
    predict.add_argument("--api-key-env", default="OPENAI_API_KEY", metavar="VAR",
                         help="with --endpoint: the environment variable holding the API key (unset: no key sent)")
    predict.add_argument("--concurrency", type=int, default=4, help="with --endpoint: requests in flight")
    predict.add_argument("--timeout-s", type=float, default=120.0, help="with --endpoint: seconds per request")
    predict.add_argument("--max-retries", type=int, default=5, help="with --endpoint: retries per sample")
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
    predict.add_argument("--no-front-view-projection", action="store_true",
                         help="as trained: the front view without the projected trajectory (the BEV still drawn)")
    predict.add_argument("--no-label-completion", action="store_true",
                         help="keep answers that name no risk as they are (default: completed with the label "
                              "sentence the model finds most likely, marked label_source=likelihood)")
    predict.add_argument("--cut-repeats", action="store_true",
                         help="local models: end each answer before the first sentence it writes a second time "
                              "(a greedy decoding loop; no caption repeats a sentence), marked cut_at_repeat=true; "
                              "the report counts them")
    predict.add_argument("--no-progress", action="store_true")
    predict.set_defaults(handler=_cmd_predict)


def _add_benches(bench_commands) -> None:
    bench_train = bench_commands.add_parser(
        "train", help="training samples/s, tokens/s and peak memory per batch size (tiny model, this machine)",
        description="Example: drivemrp bench train --json")
    bench_train.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 2, 4])
    bench_train.add_argument("--steps", type=int, default=10, help="timed steps per batch size")
    bench_train.add_argument("--full-size", action="store_true",
                             help="one GPU: a random model at Qwen2.5-VL-7B's dimensions, bf16, LoRA r=64")
    bench_train.add_argument("--json", action="store_true")
    bench_train.set_defaults(handler=_cmd_bench_train)

    from drivemrp.budget_schedule import SCHEDULES

    learn = bench_commands.add_parser(
        "learnability", help="train the tiny VLM for a CPU budget, then accuracy / macro F1 / ROUGE-L / BERTScore "
                             "on the test split against the majority and random baselines, with a learning curve",
        description="Makes (or reuses, in OUT/dataset) a procedural dataset of --num-samples, builds a tiny random "
                    "VLM, trains it with the train config for --minutes of training time (constant learning rate "
                    "after warm-up; the accuracy on a slice of the test split at --curve-points moments, the clock "
                    "paused meanwhile), predicts the test split and scores it with 'drivemrp eval' beside the "
                    "majority and random baselines. Writes OUT/learnability.json, OUT/learning_curve.png and "
                    "OUT/report/. Example: drivemrp bench learnability --minutes 30 --json")
    budget = learn.add_mutually_exclusive_group()
    budget.add_argument("--minutes", type=float, default=None,
                        help="training budget in minutes of training time (default 30; what a CPU budget buys)")
    budget.add_argument("--steps", type=int, default=None,
                        help="training budget in optimiser steps instead (the same work on any machine)")
    learn.add_argument("--data", type=Path, default=None, help="an existing dataset folder (default: make one)")
    learn.add_argument("--num-samples", type=int, default=10_000, help="size of the dataset made here")
    learn.add_argument("--out", type=Path, default=Path("runs/bench-learnability"))
    learn.add_argument("--arch", choices=["qwen2_5_vl", "llava"], default="qwen2_5_vl")
    config_arguments(learn, DEFAULT_TRAIN_CONFIG, example="optim.max_steps=600", loader=load_train_config_of)
    learn.add_argument("--curve-points", type=int, default=4, help="learning-curve measurements")
    learn.add_argument("--max-test-samples", type=int, default=500, help="test samples predicted and scored")
    learn.add_argument("--seed", type=int, default=0)
    learn.add_argument("--workers", type=int, default=None, help="render workers when making the dataset")
    learn.add_argument("--no-bertscore", action="store_true", help="skip BERTScore (faster)")
    learn.add_argument("--schedule", choices=SCHEDULES, default="constant",
                       help="learning rate over the budget: constant = the config's rate throughout (default), "
                            "linear = the config's rate falling to zero at the budget's end, hold_decay = held, "
                            "then falling to zero over the budget's last fifth (docs/lab-notes.md compares them)")
    learn.add_argument("--dims", choices=["tiny", "tiny_wide"], default="tiny_wide",
                       help="qwen2_5_vl: the tiny model's widths (default tiny_wide, which learns the risk faster "
                            "than tiny in the same minutes); a model folder in OUT is reused only at these")
    learn.add_argument("--method", choices=["sft", "sft+grpo"], default="sft",
                       help="sft+grpo: the same budget split between SFT and GRPO against the rules, beside SFT "
                            "alone on the same data and test samples (accuracy, macro F1, fact precision / recall)")
    learn.add_argument("--grpo-share", type=float, default=0.25, help="sft+grpo: the budget's share given to GRPO")
    learn.add_argument("--grpo-config", type=Path, default=DEFAULT_GRPO_CONFIG,
                       help="sft+grpo: the GRPO train config (default: configs/train/tiny_grpo_cpu.yaml)")
    learn.add_argument("--grpo-set", dest="grpo_overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="sft+grpo: override a key of the GRPO config, e.g. --grpo-set grpo.num_generations=4")
    learn.add_argument("--json", action="store_true")
    learn.set_defaults(handler=_cmd_bench_learnability)


def add_commands(commands, bench_commands) -> None:
    _add_vlm_commands(commands)
    _add_train_command(commands)
    _add_predict_command(commands)
    _add_benches(bench_commands)
