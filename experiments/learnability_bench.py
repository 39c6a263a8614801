"""``drivemrp bench learnability``: can the tiny VLM learn the risk from our pictures within a CPU budget?

1. The dataset: ``--data`` as given, or one made by ``synth`` (defaults, ``--num-samples``) in the output
   folder and reused by later runs with the same size and seed.
2. A tiny random Qwen2.5-VL (or LLaVA) built offline, its vocabulary from the dataset's texts.
3. Training with the train config (``configs/train/tiny_cpu.yaml`` unless ``--config``) for ``--minutes``
   of training time (the run stops at the first step past the budget: what a CPU budget buys) or for
   ``--steps`` optimiser steps (the same work on any machine, however busy: what the tests use). The learning
   rate stays the config's (``--schedule constant``, the default) or falls to zero over the budget
   (``--schedule linear`` / ``hold_decay``, budget-aware schedules: the step count of a time budget is not known
   in advance, its length in minutes is); no warm-up. At ``--curve-points`` moments the accuracy on a fixed
   slice of the test split is measured by generation (the clock is paused meanwhile): the learning curve. Beside
   it, the accuracy when the model continues each sample's *reference* answer from its risk header: the gap
   between the two is the error made in the model's own scene description and analysis.
4. Prediction on the test split (``--max-test-samples``) and the DriveMRP metric (``drivemrp eval``: ROUGE,
   BERTScore, accuracy / macro recall / F1) next to the majority and random baselines scored in the same run.

Output folder: ``dataset/`` (if made here), ``model/``, ``train/``, ``preds/``, ``report/`` (eval's report),
``learning_curve.png``, ``learnability.json``.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.machine import describe_machine, print_bench_report
from drivemrp.budget_schedule import DECAY_SHARE, SCHEDULES, budget_lr_factor
from drivemrp.vlm.tiny_models import TOY_WIDTHS

# The tiny Qwen's widths the bench builds: the wider one learns the risk faster in the same CPU minutes.
DEFAULT_DIMS = "tiny_wide"

CURVE_SLICE = 48
SNAPSHOT = "sft-snapshot"


def save_snapshot(model, processor, folder: Path) -> None:
    """The model being trained as a plain model folder with its processor (a LoRA merged into a copy, so
    training goes on with the adapter)."""
    import copy

    shutil.rmtree(folder, ignore_errors=True)
    if hasattr(model, "merge_and_unload"):
        model = copy.deepcopy(model).merge_and_unload()
    model.save_pretrained(str(folder))
    processor.save_pretrained(str(folder))
REFERENCE_TAIL_TOKENS = 64   # a risk section: a sentence of reasons, then the label sentence


def _dataset(out_dir: Path, data: Path | None, num_samples: int, seed: int, workers: int | None,
             progress: bool = True) -> Path:
    if data is not None:
        if not (data / "metadata.json").is_file():
            raise DriveMRPError(f"{data}: no metadata.json; expected a dataset folder made by 'drivemrp synth'")
        return data
    folder = out_dir / "dataset"
    meta = folder / "metadata.json"
    if meta.is_file():
        made = json.loads(meta.read_text(encoding="utf-8"))
        if made.get("seed") == seed and made.get("config", {}).get("dataset", {}).get("num_samples") == num_samples:
            return folder   # made by an earlier run with the same size and seed
        shutil.rmtree(folder)
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    overrides = [f"dataset.num_samples={num_samples}", f"seed={seed}"]
    if workers:
        overrides.append(f"workers={workers}")
    config = load_config(SynthConfig, None, overrides)
    run_synth(config, folder, ProceduralSource(config.procedural, config.seed), progress=progress)
    return folder


def _curve_rows(data_dir: Path, inputs) -> list[dict]:
    """The test slice as prompt rows, each with ``reference_prefix``: its reference answer up to and including
    the risk section's header (None where the answer has none)."""
    from drivemrp.vlm.inputs import read_split_rows

    rows = read_split_rows(data_dir, "test", inputs, with_answer=True, max_samples=CURVE_SLICE)
    return [{**row, "messages": row["messages"][:-1],
             "reference_prefix": reference_analysis_prefix(row["messages"][-1]["content"][0]["text"])}
            for row in rows]


def reference_analysis_prefix(answer: str) -> str | None:
    """``answer`` through its last risk header (the scene description and trajectory analysis, then the
    header): what the model continues to name the risk after the reference's own analysis."""
    from drivemrp.vlm.label_completion import RISK_HEADER

    at = answer.lower().rfind(RISK_HEADER.lower())
    return None if at < 0 else answer[:at + len(RISK_HEADER)]


def slice_accuracy(model, processor, rows: list[dict], *, max_new_tokens: int, batch_size: int = 8) -> dict:
    """Accuracy and parseable share of generated answers on prompt rows (``label`` holds the truth), and
    ``accuracy_after_reference_analysis``: the share of rows with a ``reference_prefix`` whose risk the model
    names right when it continues that prefix. The gap between the two is the part of the error made in the
    model's own scene description and analysis; what the second misses, it misses with the reference text."""
    from drivemrp.label_parser import parse_risk_label
    from drivemrp.vlm.label_completion import RISK_HEADER
    from drivemrp.vlm.predict import generate_texts

    tokenizer = processor.tokenizer
    side, tokenizer.padding_side = tokenizer.padding_side, "left"
    was_training = model.training
    model.eval()
    continued = [row for row in rows if row.get("reference_prefix")]
    try:
        parsed, after_reference = [], []
        for first in range(0, len(rows), batch_size):
            chunk = rows[first:first + batch_size]
            parsed += [parse_risk_label(t) for t in generate_texts(model, processor, chunk,
                                                                   max_new_tokens=max_new_tokens)]
        for first in range(0, len(continued), batch_size):
            chunk = continued[first:first + batch_size]
            tails = generate_texts(model, processor, chunk, max_new_tokens=REFERENCE_TAIL_TOKENS,
                                   answer_prefixes=[row["reference_prefix"] for row in chunk])
            after_reference += [parse_risk_label(f"{RISK_HEADER} {tail}") for tail in tails]
    finally:
        tokenizer.padding_side = side
        model.train(was_training)
    correct = sum(p == row["label"] for p, row in zip(parsed, rows))
    right_after = sum(p == row["label"] for p, row in zip(after_reference, continued))
    return {"accuracy": correct / len(rows), "parseable": sum(p is not None for p in parsed) / len(rows),
            "accuracy_after_reference_analysis": right_after / len(continued) if continued else None}


def _budget_callback(minutes: float | None, steps: int | None, curve_points: int, measure,
                     schedule: str = "constant", snapshot=None):
    """The training budget: ``minutes`` of training time or ``steps`` optimiser steps (exactly one is given).
    ``snapshot``: ``(share, save)``: ``save(model)`` once, when the budget's used share first reaches ``share``
    (its time not counted): the model a shorter budget would have left, under a constant learning rate."""
    from transformers import TrainerCallback

    class TrainingBudget(TrainerCallback):
        """Stops training when the budget is used up (a step budget is the trainer's own ``max_steps``);
        ``measure(model)`` at each of ``curve_points`` even shares of the budget, its own time not counted.
        ``schedule="linear"`` / ``"hold_decay"``: the trainer's (constant) schedule is made to scale every learning
        rate by :func:`budget_lr_factor` of the budget's used share (the clock's, or the step count's)."""

        def __init__(self):
            self.start = None
            self.paused_s = 0.0
            self.pending = [(k + 1) / curve_points for k in range(curve_points)]
            self.curve: list[dict] = []
            self.stopped_at_min = None
            self.snapshot_at = None  # {"train_minutes", "step"} where the snapshot was taken

        def training_minutes(self) -> float:
            return (time.perf_counter() - self.start - self.paused_s) / 60

        def used_share(self, step: int) -> float:
            return step / steps if steps else self.training_minutes() / minutes

        def lr_factor(self, step: int) -> float:
            return budget_lr_factor(self.used_share(step), 1.0, DECAY_SHARE.get(schedule, 1.0))

        def on_train_begin(self, args, state, control, lr_scheduler=None, **kwargs):
            self.start = time.perf_counter()
            if schedule in DECAY_SHARE:
                # The trainer's LambdaLR (Accelerate may wrap it) steps after every optimiser step; its
                # factors become the budget's, so the logged learning rate is the one used.
                inner = getattr(lr_scheduler, "scheduler", lr_scheduler)
                if not hasattr(inner, "lr_lambdas"):
                    raise DriveMRPError(f"--schedule {schedule} needs the trainer's LambdaLR schedule, got "
                                        f"{type(inner).__name__}; use --schedule constant")
                inner.lr_lambdas = [lambda step: self.lr_factor(step) for _ in inner.lr_lambdas]

        def on_train_end(self, args, state, control, **kwargs):
            if self.stopped_at_min is None:   # ended by its step count before the budget
                self.stopped_at_min = self.training_minutes()

        def on_step_end(self, args, state, control, model=None, **kwargs):
            elapsed = self.training_minutes()
            used = self.used_share(state.global_step)
            if snapshot is not None and self.snapshot_at is None and used >= snapshot[0]:
                paused = time.perf_counter()
                snapshot[1](model)
                self.snapshot_at = {"train_minutes": round(elapsed, 3), "step": state.global_step}
                self.paused_s += time.perf_counter() - paused
            if used >= 1.0:
                control.should_training_stop = True
                self.stopped_at_min = elapsed
            if self.pending and (used >= self.pending[0] or control.should_training_stop):
                while self.pending and self.pending[0] <= used:
                    self.pending.pop(0)
                if control.should_training_stop:
                    self.pending.clear()
                paused = time.perf_counter()
                self.curve.append({"train_minutes": round(elapsed, 3), "step": state.global_step,
                                   **measure(model)})
                self.paused_s += time.perf_counter() - paused
            return control

    return TrainingBudget()


def _caption_tokens(tokenizer, data_dir: Path, inputs, limit: int = 400) -> int:
    """The longest caption in tokens among the first ``limit`` train samples (read from the split file only)."""
    from drivemrp.vlm.inputs import read_split_rows

    rows = read_split_rows(data_dir, "train", inputs, max_samples=limit)
    lengths = [len(tokenizer(row["messages"][-1]["content"][0]["text"])["input_ids"]) for row in rows]
    return max(lengths) if lengths else 256


def _plot(curve: list[dict], majority: float, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    ax.plot([0] + [p["train_minutes"] for p in curve], [0] + [p["accuracy"] for p in curve], "o-",
            label=f"tiny VLM, test slice of {CURVE_SLICE}")
    ax.plot([0] + [p["train_minutes"] for p in curve], [0] + [p["parseable"] for p in curve], "s--", alpha=0.6,
            label="answers naming a risk on their own")
    after = [(p["train_minutes"], p["accuracy_after_reference_analysis"]) for p in curve
             if p.get("accuracy_after_reference_analysis") is not None]
    if after:
        ax.plot([0] + [m for m, _ in after], [0] + [a for _, a in after], "^-.",
                label="risk named after the reference analysis")
    ax.axhline(majority, color="grey", linestyle=":", label=f"majority baseline {majority:.2f}")
    ax.set_xlabel("training minutes (CPU)")
    ax.set_ylabel("accuracy / share")
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _check_reused_widths(model_dir: Path, dims: str) -> None:
    """A model folder left by an earlier run is reused only at the widths asked for (a reused tiny model would
    otherwise be measured under tiny_wide's name)."""
    config = json.loads((model_dir / "config.json").read_text(encoding="utf-8"))
    hidden = config.get("text_config", config).get("hidden_size")
    if hidden != TOY_WIDTHS[dims][0]:
        raise DriveMRPError(f"{model_dir / 'config.json'}: text_config.hidden_size {hidden}, expected "
                            f"{TOY_WIDTHS[dims][0]} for --dims {dims}; remove the folder or pass the dims it was "
                            "built with")


def split_verdict_agreement(predictions: Path, data_dir: Path, inputs, split: str = "test") -> dict:
    """:func:`drivemrp.eval.verdict_agreement.verdict_agreement` of the predicted samples of ``split`` ({} for
    captions in the numbers style)."""
    from drivemrp.eval.predictions import read_predictions
    from drivemrp.eval.verdict_agreement import verdict_agreement
    from drivemrp.vlm.inputs import read_split_rows

    generated = read_predictions(predictions).texts
    reference = {row["id"]: row["messages"][-1]["content"][0]["text"]
                 for row in read_split_rows(data_dir, split, inputs, with_answer=True) if row["id"] in generated}
    return verdict_agreement({k: v for k, v in generated.items() if k in reference}, reference)


def _check_arguments(minutes, steps, schedule: str, curve_points: int, dims: str) -> None:
    if (minutes is None) == (steps is None):
        raise DriveMRPError("give one training budget: --minutes or --steps")
    if minutes is not None and minutes <= 0:
        raise DriveMRPError(f"--minutes {minutes}: expected a positive training budget")
    if steps is not None and steps < 1:
        raise DriveMRPError(f"--steps {steps}: expected a positive number of training steps")
    if schedule not in SCHEDULES:
        raise DriveMRPError(f"--schedule {schedule!r}: expected one of {', '.join(SCHEDULES)}")
    if curve_points < 1:
        raise DriveMRPError(f"--curve-points {curve_points}: expected an integer >= 1")
    if dims not in TOY_WIDTHS:
        raise DriveMRPError(f"--dims {dims!r}: expected one of {', '.join(TOY_WIDTHS)}")


def _predict_and_score(summary: dict, arch: str, data_dir: Path, out_dir: Path, config, max_new_tokens: int,
                       max_test_samples: int, seed: int, use_bertscore: bool, progress: bool = True):
    """The trained model's predictions on the test split, the majority and random baselines on the same
    samples, and eval's report of the three: (predictions file, predict's counts, the report)."""
    from drivemrp.eval.baselines import baseline_predictions, write_predictions
    from drivemrp.eval.report import evaluate
    from drivemrp.eval.split_view import split_view
    from drivemrp.vlm.predict import predict_split

    preds_dir = out_dir / "preds"
    shutil.rmtree(preds_dir, ignore_errors=True)
    preds_dir.mkdir()
    model_preds = preds_dir / f"tiny_{arch}.jsonl"
    predicted = predict_split(summary["predict_model"], str(data_dir), "test", model_preds,
                              adapter=summary["adapter"], inputs=config.inputs, batch_size=8,
                              max_new_tokens=max_new_tokens, max_samples=max_test_samples, progress=progress)
    # The baselines on the same test samples as the model.
    kept = {json.loads(line)["id"] for line in model_preds.read_text(encoding="utf-8").splitlines()}
    scored_split = split_view(data_dir, "test", kept, out_dir / "scored")
    for kind in ("majority", "random"):
        records = baseline_predictions(kind, scored_split, "test", seed=seed)
        write_predictions(records, preds_dir / f"{kind}.jsonl")
    report = evaluate([model_preds, preds_dir / "majority.jsonl", preds_dir / "random.jsonl"], scored_split, "test",
                      out_dir / "report", use_bertscore=use_bertscore)
    return model_preds, predicted, report


def _train_config(out_dir: Path, model_dir: Path, data_dir: Path, config_path: Path | None, overrides: list[str],
                  steps: int | None, seed: int):
    """The train config of a budgeted run, its output folder emptied (a budget is measured from scratch, never
    resumed)."""
    from drivemrp.config import load_config
    from drivemrp.vlm.train_config import TrainConfig

    train_dir = out_dir / "train"
    shutil.rmtree(train_dir, ignore_errors=True)
    return load_config(TrainConfig, config_path, [
        f"model={model_dir}", f"data={data_dir}", f"output_dir={train_dir}", f"optim.max_steps={steps or 10000000}",
        "optim.scheduler=constant", "optim.warmup_ratio=0.0", "eval_split=", "report_to=none", "save_steps=10000000",
        "resume=false", f"seed={seed}", *overrides])


def _tiny_model(out_dir: Path, data_dir: Path, arch: str, dims: str, seed: int) -> Path:
    """The run's untrained tiny model: built in ``OUT/model-ARCH``, or reused from there at the same widths."""
    from drivemrp.vlm.tiny_models import build_tiny_model

    model_dir = out_dir / f"model-{arch}"
    if not (model_dir / "config.json").is_file():
        # the widths are the Qwen's: LLaVA's tiny model has one size
        build_tiny_model(arch, model_dir, data_dir=data_dir, seed=seed, dims=dims if arch == "qwen2_5_vl" else "tiny")
    elif arch == "qwen2_5_vl":
        _check_reused_widths(model_dir, dims)
    return model_dir


def run_learnability(*, out_dir: Path, minutes: float | None, data: Path | None, num_samples: int, arch: str,
                     config_path: Path | None, overrides: list[str], curve_points: int, max_test_samples: int,
                     seed: int, workers: int | None, use_bertscore: bool = True, schedule: str = "constant",
                     dims: str = DEFAULT_DIMS, steps: int | None = None, snapshot_at_share: float | None = None,
                     progress: bool = True) -> dict:
    """One budgeted run (the module docstring); ``snapshot_at_share``: also keep the model as it was at that
    share of the budget in ``OUT/sft-snapshot`` (``bench learnability --method sft+grpo`` goes on from it)."""
    from drivemrp.vlm.train import train

    _check_arguments(minutes, steps, schedule, curve_points, dims)
    out_dir.mkdir(parents=True, exist_ok=True)
    data_dir = _dataset(out_dir, data, num_samples, seed, workers, progress)
    model_dir = _tiny_model(out_dir, data_dir, arch, dims, seed)
    config = _train_config(out_dir, model_dir, data_dir, config_path, overrides, steps, seed)
    from drivemrp.vlm.processors import load_processor

    max_new_tokens = _caption_tokens(load_processor(str(model_dir)).tokenizer, data_dir, config.inputs) + 16
    curve_rows = _curve_rows(data_dir, config.inputs)
    if not curve_rows:
        raise DriveMRPError(f"{data_dir}: the test split is empty")
    holder = {}

    def measure(model):
        return slice_accuracy(model, holder["processor"], curve_rows, max_new_tokens=max_new_tokens)

    snapshot = None
    if snapshot_at_share is not None:
        snapshot = (snapshot_at_share, lambda model: save_snapshot(model, holder["processor"], out_dir / SNAPSHOT))
    budget = _budget_callback(minutes, steps, curve_points, measure, schedule, snapshot)

    from transformers import TrainerCallback

    class GrabProcessor(TrainerCallback):   # the trainer's processor (with the run's pixel budget) for the curve
        def on_train_begin(self, args, state, control, processing_class=None, **kwargs):
            holder["processor"] = processing_class

    summary = train(config, callbacks=[GrabProcessor(), budget])
    model_preds, predicted, report = _predict_and_score(summary, arch, data_dir, out_dir, config, max_new_tokens,
                                                        max_test_samples, seed, use_bertscore, progress)
    model_scores, majority, random_scores = report["methods"].values()
    verdicts = split_verdict_agreement(model_preds, data_dir, config.inputs)
    parsed = sum(1 for s in model_scores["per_sample"] if s["predicted"] is not None)
    result = {
        "benchmark": "learnability", "machine": describe_machine(), "arch": arch, "mode": config.mode,
        "data": str(data_dir), "test_samples": report["num_samples"],
        "train_minutes": round(budget.stopped_at_min or 0.0, 2),
        "budget_minutes": minutes, "budget_steps": steps, "schedule": schedule, "global_step": summary["global_step"],
        "vision_label_loss_weight": config.vision_label_loss_weight,
        "decoder_label_loss_weight": config.decoder_label_loss_weight,
        "dims": dims if arch == "qwen2_5_vl" else None,
        "train_samples_seen": summary["global_step"] * config.optim.batch_size * config.optim.gradient_accumulation,
        "tokens_per_image": summary["tokens_per_image"], "parameters": summary["parameters"],
        # eval's figures are percentages; the bench's are fractions (0.60 = 60 %).
        "accuracy": model_scores["accuracy"] / 100, "macro_recall": model_scores["macro_recall"] / 100,
        "macro_f1": model_scores["macro_f1"] / 100, "rougeL": model_scores["rougeL"],
        "bertscore": model_scores["bertscore"], "parseable_share": parsed / max(1, report["num_samples"]),
        # the explanations' truth (fractions, as report.json keeps them)
        "fact_precision": model_scores.get("fact_precision"), "fact_recall": model_scores.get("fact_recall"),
        # answers that named a risk on their own (the rest were completed by the label sentence's likelihood)
        "generated_label_share": (parsed - predicted["label_completed"]) / max(1, report["num_samples"]),
        "majority_accuracy": majority["accuracy"] / 100, "majority_macro_f1": majority["macro_f1"] / 100,
        "random_accuracy": random_scores["accuracy"] / 100, "random_macro_f1": random_scores["macro_f1"] / 100,
        "accuracy_over_majority": (model_scores["accuracy"] / majority["accuracy"]) if majority["accuracy"] else None,
        "learning_curve": budget.curve, "predict_samples_per_s": predicted["samples_per_s"],
        # on the curve's test slice at the end: the model continuing the reference scene description and analysis
        "accuracy_after_reference_analysis": (budget.curve[-1].get("accuracy_after_reference_analysis")
                                              if budget.curve else None),
        # verdict-style captions only: per fact, the share of answers deciding it as the reference does
        "verdict_agreement": verdicts,
        "report": str(out_dir / "report" / "report.md"), "plot": str(out_dir / "learning_curve.png"),
        # what later steps predict with (experiment generalization): the untrained and the trained model
        "base_model": str(model_dir), "trained_model": summary["predict_model"], "adapter": summary["adapter"],
        "max_new_tokens": max_new_tokens,
        "snapshot": None if budget.snapshot_at is None else {**budget.snapshot_at, "model": str(out_dir / SNAPSHOT)}}
    _plot(budget.curve, result["majority_accuracy"], out_dir / "learning_curve.png",
          f"bench learnability: tiny {arch}, mode {config.mode}, "
          + (f"{minutes:g} min budget" if steps is None else f"{steps} step budget"))
    atomic_write_text(out_dir / "learnability.json", json.dumps(result, indent=1))
    return result


def run_learnability_bench(*, as_json: bool, **kwargs) -> int:
    result = run_learnability(**kwargs)
    curve = ", ".join(f"{p['train_minutes']:.1f} min {p['accuracy']:.2f}" for p in result["learning_curve"])
    after = result["accuracy_after_reference_analysis"]
    tokens = ", ".join(f"{k} {v}" for k, v in result["tokens_per_image"].items())
    lines = [
        f"tiny {result['arch']}" + (f" at {result['dims']} widths" if result.get("dims") else "")
        + f" ({result['mode']}, {result['parameters']['trainable']:,} trainable parameters, "
        f"learning rate {result['schedule']}"
        + (f", label loss on the image features x{result['vision_label_loss_weight']:g}"
           if result.get("vision_label_loss_weight") else "")
        + (f", label loss on the decoder's answer states x{result['decoder_label_loss_weight']:g}"
           if result.get("decoder_label_loss_weight") else "") + "), "
        f"{result['train_minutes']} training minutes, {result['global_step']} steps, tokens per image: {tokens}",
        f"test ({result['test_samples']} samples): accuracy {result['accuracy']:.3f}, macro recall "
        f"{result['macro_recall']:.3f}, macro F1 {result['macro_f1']:.3f}, ROUGE-L {result['rougeL']:.1f}, BERTScore "
        + (f"{result['bertscore']:.1f}" if result["bertscore"] is not None else "off")
        + (f", fact precision {result['fact_precision']:.3f}, recall {result['fact_recall']:.3f}"
           if result.get("fact_precision") is not None else "")
        + f", parseable {100 * result['parseable_share']:.0f}% ({100 * result['generated_label_share']:.0f}% "
          f"named a risk on their own, the rest completed by likelihood)",
        f"baselines: majority accuracy {result['majority_accuracy']:.3f} (macro F1 {result['majority_macro_f1']:.3f}), "
        f"random {result['random_accuracy']:.3f} (macro F1 {result['random_macro_f1']:.3f}); model / majority = "
        + (f"{result['accuracy_over_majority']:.2f}x" if result["accuracy_over_majority"] is not None else "n/a"),
        f"learning curve (test slice of {CURVE_SLICE}): {curve}; plot {result['plot']}; report {result['report']}",
        "risk named right after the reference's own scene description and analysis (same slice, at the end): "
        + (f"{after:.2f}" if after is not None else "n/a")
        + " (the rest of the gap to 1 is the label read wrong even from the reference text)"]
    if result["verdict_agreement"]:
        lines.append("analysis verdicts as the reference's (model / always the more common; risky cases named): "
                     + ", ".join(f"{fact} {v['model']:.2f} / {v['majority']:.2f}; "
                                 + (f"{v['risky_recall']:.2f}" if v["risky_recall"] is not None else "n/a")
                                 for fact, v in result["verdict_agreement"].items()))
    return print_bench_report(result, lines, as_json=as_json)
