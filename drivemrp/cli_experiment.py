"""The paper's experiments as commands: ``experiment ablation`` (Table 4's input variants), ``experiment
compare`` (Tables 1 / 3: zero-shot vs fine-tuned models from prediction files) and ``experiment generalization``
(the zero-shot real-world experiment: procedural training, real-scene tests, false alarms on expert drives)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from drivemrp.cli_common import REPO_CONFIGS, config_file, set_argument

DEFAULT_TRAIN_CONFIG = REPO_CONFIGS / "train" / "tiny_cpu.yaml"


def _ablation_config_of(args):
    from drivemrp.vlm.train import load_train_config

    overrides = [*args.overrides, f"data={args.data}"] + ([f"model={args.model}"] if args.model else [])
    return load_train_config(config_file(args.config, DEFAULT_TRAIN_CONFIG), overrides)


def _cmd_ablation(args) -> int:
    from drivemrp.experiments.ablation import VARIANTS, run_ablation

    config = _ablation_config_of(args)
    result = run_ablation(config=config, out_dir=args.out, variants=args.variant or list(VARIANTS),
                          max_test_samples=args.max_test_samples, use_bertscore=not args.no_bertscore,
                          progress=not args.no_progress)
    for row in result["rows"] + result["baselines"]:
        print(f"{row['name']}: accuracy {row['accuracy']:.1f}, macro F1 {row['macro_f1']:.1f}, ROUGE-L "
              f"{row['rougeL']:.1f}")
    print(result["ordering"].strip())
    print(f"table: {args.out / 'ablation.md'}; plot: {result['plot']}")
    return 0


def _cmd_compare(args) -> int:
    from drivemrp.eval.comparison import run_comparison

    result = run_comparison(args.pred, args.data, args.split, args.out, use_bertscore=not args.no_bertscore,
                            quote_paper=not args.no_paper_rows)
    for row in result["rows"]:
        print(f"{row['name']}: accuracy {row['accuracy']:.1f}, macro F1 {row['macro_f1']:.1f}")
    print(f"table: {args.out / 'comparison.md'}")
    return 0


def _generalization_config_of(args):
    from drivemrp.vlm.train import load_train_config

    return load_train_config(config_file(args.config, DEFAULT_TRAIN_CONFIG), list(args.overrides))


def _real_folders(args) -> list[Path]:
    if args.real:
        return list(args.real)
    return [Path(p) for p in os.environ.get("DRIVEMRP_REAL_DATA", "").split(os.pathsep) if p]


def _cmd_generalization(args) -> int:
    from drivemrp.experiments.generalization import MODEL_TITLES, run_generalization

    result = run_generalization(
        out_dir=args.out, real=_real_folders(args), data=args.data, num_samples=args.num_samples,
        minutes=30.0 if args.minutes is None and args.steps is None else args.minutes, steps=args.steps,
        real_samples=args.real_samples, max_test_samples=args.max_test_samples, seed=args.seed,
        workers=args.workers, anchor_every_s=args.anchor_every_s, use_bertscore=not args.no_bertscore,
        config_path=config_file(args.config, DEFAULT_TRAIN_CONFIG), overrides=args.overrides,
        progress=not args.no_progress)
    if args.json:
        keys = ("in_domain_accuracy", "real_scene_accuracy", "real_scene_macro_f1", "real_scene_samples",
                "transfer_gap", "expert_false_alarm_rate", "expert_drives", "train_minutes", "train_steps",
                "test_sets", "machine", "table")
        print(json.dumps({k: result[k] for k in keys}))
        return 0
    for model, row in result["rows"].items():
        alarms = row["expert"]
        print(f"{MODEL_TITLES[model]}: in-domain accuracy {row['in_domain']['accuracy']:.1f}, real scenes "
              f"{row['real']['accuracy']:.1f} (macro F1 {row['real']['macro_f1']:.1f}, {row['real']['samples']} "
              f"samples), false alarms on expert drives "
              + ("n/a" if alarms["false_alarm_rate"] is None else
                 f"{100 * alarms['false_alarm_rate']:.1f} % of {alarms['expert_drives']}"))
    print(f"table: {result['table']}")
    return 0


def add_commands(commands, bench_commands) -> None:
    experiment = commands.add_parser("experiment", help="the paper's experiments: input ablation, model comparison")
    actions = experiment.add_subparsers(dest="experiment_command", metavar="ACTION", required=True)
    ablation = actions.add_parser(
        "ablation", help="train and score the paper's Table 4 input variants with one train config",
        description="Variants: bev_front_no_projection (BEV + front view without the projected path), "
                    "front_projection (front view + projection), bev_front_projection (all three), waypoints_text "
                    "(the path as numbers in the prompt, trajectory-free images). Each trains with the same "
                    "config and budget, predicts the test split and is scored by 'drivemrp eval' on the same "
                    "samples; OUT/ablation.md in the paper's layout, the paper's full-input row quoted beside "
                    "ours. Resumable: a finished variant is not redone. The dataset needs the trajectory-free "
                    "images (synth --set dataset.write_plain_images=true). Example: drivemrp experiment ablation "
                    "--data runs/dataset --model runs/tiny-qwen2_5_vl --config configs/train/tiny_cpu.yaml "
                    "--out runs/ablation")
    ablation.add_argument("--data", type=Path, required=True, help="dataset folder (with plain images)")
    ablation.add_argument("--model", default=None, help="base model folder or hub id (default: the config's)")
    ablation.add_argument("--config", type=Path, default=DEFAULT_TRAIN_CONFIG,
                          help="train config (default: configs/train/tiny_cpu.yaml)")
    set_argument(ablation, "override a train-config key for every variant, e.g. --set optim.max_steps=600; repeatable",
                 example="optim.max_steps=600", loader=_ablation_config_of)
    ablation.add_argument("--variant", action="append", default=None, help="run only these variants; repeatable")
    ablation.add_argument("--out", type=Path, default=Path("runs/ablation"))
    ablation.add_argument("--max-test-samples", type=int, default=None, help="score the first N test samples")
    ablation.add_argument("--no-bertscore", action="store_true")
    ablation.add_argument("--no-progress", action="store_true")
    ablation.set_defaults(handler=_cmd_ablation)

    compare = actions.add_parser(
        "compare", help="the paper's Tables 1 / 3 (zero-shot vs fine-tuned, several models) from prediction files",
        description="Each --pred MODEL:SETTING=PATH names a predictions file (drivemrp predict, local or "
                    "--endpoint) with its model and setting (zero-shot or fine-tuned); all are scored by 'drivemrp "
                    "eval' on the same split and OUT/comparison.md lists them by model, zero-shot first, the "
                    "paper's quoted rows beside them. Example: drivemrp experiment compare --data runs/dataset "
                    "--pred Qwen2.5-VL-7B:zero-shot=runs/preds/qwen7b.jsonl --pred "
                    "Qwen2.5-VL-7B:fine-tuned=runs/preds/qwen7b-lora.jsonl --out runs/compare")
    compare.add_argument("--data", type=Path, required=True)
    compare.add_argument("--split", default="test")
    compare.add_argument("--pred", action="append", required=True, metavar="MODEL:SETTING=PATH")
    compare.add_argument("--out", type=Path, default=Path("runs/compare"))
    compare.add_argument("--no-bertscore", action="store_true")
    compare.add_argument("--no-paper-rows", action="store_true", help="leave the paper's quoted rows out")
    compare.set_defaults(handler=_cmd_compare)

    _add_generalization(actions)


def _add_generalization(actions) -> None:
    """``experiment generalization``'s parser."""
    general = actions.add_parser(
        "generalization", help="train on procedural scenes, test zero-shot on real scenes and on expert drives",
        description="Trains the tiny Qwen on a procedural dataset (made in OUT/in_domain/dataset, or --data) for "
                    "--minutes of training time, exports each --real folder (CommonRoad *.xml scenarios with every "
                    "recorded car as the ego, Argoverse 2 logs, or nuPlan log DBs with their maps in FOLDER/maps "
                    "or $NUPLAN_MAPS_ROOT), makes a real-scene test set of about "
                    "--real-samples from them (labels balanced where the scenes allow) and the expert set (each "
                    "logged drive scored as driven; those without risk by the rules count), and scores the base "
                    "and the fine-tuned model on the in-domain test split, each real set and the expert drives. "
                    "Writes OUT/generalization.md (the paper's real-world table layout) and "
                    "OUT/generalization.json; resumable. Example: drivemrp experiment generalization --real "
                    "data/commonroad --real data/av2 --minutes 30 --json")
    general.add_argument("--real", type=Path, action="append", default=None,
                         help="a folder of real scenes: CommonRoad *.xml, Argoverse 2 logs or nuPlan *.db; repeatable "
                              "(default: "
                              "the folders in $DRIVEMRP_REAL_DATA, separated by ':')")
    general.add_argument("--data", type=Path, default=None, help="procedural training dataset (default: make one)")
    general.add_argument("--num-samples", type=int, default=10_000, help="size of the training dataset made here")
    budget = general.add_mutually_exclusive_group()
    budget.add_argument("--minutes", type=float, default=None, help="training minutes (default 30)")
    budget.add_argument("--steps", type=int, default=None, help="optimiser steps instead (the same on any machine)")
    general.add_argument("--real-samples", type=int, default=1100,
                         help="real-scene test samples asked for in all (default 1100: where a scene set runs out "
                              "of a label the balance leaves it a few short, and the test set should hold 1,000)")
    general.add_argument("--anchor-every-s", type=float, default=0.5,
                         help="one real scene every this many seconds of a recording (default 0.5: the shared "
                              "recordings are seconds long)")
    general.add_argument("--max-test-samples", type=int, default=None,
                         help="predict at most this many samples of each test set (default: all; in domain 500)")
    general.add_argument("--config", type=Path, default=DEFAULT_TRAIN_CONFIG,
                         help="train config (default: configs/train/tiny_cpu.yaml)")
    set_argument(general, "override a train-config key, e.g. --set optim.batch_size=4; repeatable",
                 example="optim.batch_size=4", loader=_generalization_config_of)
    general.add_argument("--out", type=Path, default=Path("runs/generalization"))
    general.add_argument("--seed", type=int, default=0)
    general.add_argument("--workers", type=int, default=None, help="processes for export and synth")
    general.add_argument("--no-bertscore", action="store_true")
    general.add_argument("--no-progress", action="store_true")
    general.add_argument("--json", action="store_true", help="print one line of JSON with the headline figures")
    general.set_defaults(handler=_cmd_generalization)
