"""``drivemrp bench learnability --method sft+grpo``: one CPU budget split between SFT and GRPO, against SFT alone.

1. SFT alone: ``bench learnability`` for the whole budget (``OUT/sft``), with the model kept as it was at
   ``1 - grpo_share`` of the budget. Under the bench's constant learning rate that snapshot is the model a
   shorter SFT budget leaves, so one SFT run gives both arms their SFT. Under ``--schedule hold_decay`` the rate
   is held until the budget's last fifth, so with a GRPO share of a fifth or more the snapshot is SFT at the held
   rate, before the decay that only the SFT-alone arm then gets.
2. GRPO from the snapshot for the rest of the budget (``OUT/grpo``: the GRPO config, ``configs/train/
   tiny_grpo_cpu.yaml`` unless ``--grpo-config``), rewarded from each sample's record.
3. Both models predict the same test samples and ``drivemrp eval`` scores them: accuracy, macro F1, fact
   precision and fact recall; the GRPO run's reward curve (each reward's mean per logged step) is plotted.

Writes ``OUT/learnability_sft_grpo.json`` and ``OUT/grpo_curve.png``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.experiments.learnability_bench import (_budget_callback, _predict_and_score, run_learnability)
from drivemrp.machine import describe_machine, print_bench_report

DEFAULT_GRPO_SHARE = 0.25


def _arm(report_scores: dict, train_minutes: float) -> dict:
    """One arm's figures as fractions (eval's accuracy and F1 are percentages, its fact scores fractions)."""
    return {"accuracy": report_scores["accuracy"] / 100, "macro_f1": report_scores["macro_f1"] / 100,
            "fact_precision": report_scores.get("fact_precision"), "fact_recall": report_scores.get("fact_recall"),
            "train_minutes": round(train_minutes, 2), "fact_by_kind": report_scores.get("fact_by_kind")}


def _grpo_config(snapshot: Path, data_dir: str, out_dir: Path, config_path: Path | None, overrides: list[str],
                 steps: int | None, seed: int, max_new_tokens: int):
    """The GRPO run's config: the config file's rewards and sampling, the snapshot as the model, a constant rate,
    answers as long as prediction's (the longest caption's tokens and a margin: a cut answer loses its risk)."""
    from drivemrp.config import load_config
    from drivemrp.vlm.train_config import TrainConfig

    train_dir = out_dir / "train"
    shutil.rmtree(train_dir, ignore_errors=True)
    return load_config(TrainConfig, config_path, [
        "method=grpo", f"model={snapshot}", f"data={data_dir}", f"output_dir={train_dir}",
        f"optim.max_steps={steps or 10000000}", "optim.scheduler=constant", "optim.warmup_ratio=0.0",
        "report_to=none", "save_steps=10000000", "resume=false", f"seed={seed}",
        f"grpo.max_completion_length={max_new_tokens}", *overrides])


def _plot_curve(curve: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.6), dpi=120)
    steps = [p["step"] for p in curve]
    for key, style in (("fact_precision", "o-"), ("fact_recall", "s-"), ("label", "^-"), ("format", "x:")):
        if any(key in p for p in curve):
            ax.plot(steps, [p.get(key) for p in curve], style, label=f"{key.replace('_', ' ')} reward")
    ax2 = ax.twinx()
    ax2.plot(steps, [p["reward"] for p in curve], "k--", alpha=0.6, label="weighted reward")
    ax.set_xlabel("GRPO step")
    ax.set_ylabel("mean reward of the sampled answers")
    ax2.set_ylabel("weighted reward")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    lines, labels = ax.get_legend_handles_labels()
    more, more_labels = ax2.get_legend_handles_labels()
    ax.legend(lines + more, labels + more_labels, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16),
              ncol=3, frameon=False)  # under the axes: the curves fill the plot
    ax.set_title("GRPO against the rules: rewards over steps", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_sft_grpo(*, out_dir: Path, minutes: float | None, steps: int | None, grpo_share: float,
                 grpo_config_path: Path | None, grpo_overrides: list[str], seed: int, max_test_samples: int,
                 use_bertscore: bool, **learnability) -> dict:
    """Both arms on the same data and test samples (module docstring); ``learnability``: the rest of
    :func:`run_learnability`'s arguments (data, arch, the SFT config ...)."""
    from drivemrp.vlm.grpo_train import reward_curve
    from drivemrp.vlm.train import train

    if not 0.0 < grpo_share < 1.0:
        raise DriveMRPError(f"--grpo-share {grpo_share}: expected a share of the budget between 0 and 1")
    sft = run_learnability(out_dir=out_dir / "sft", minutes=minutes, steps=steps, seed=seed,
                           max_test_samples=max_test_samples, use_bertscore=use_bertscore,
                           snapshot_at_share=1.0 - grpo_share, **learnability)
    if sft["snapshot"] is None:
        raise DriveMRPError("the SFT run ended before the snapshot for GRPO was taken")
    grpo_dir = out_dir / "grpo"
    grpo_dir.mkdir(parents=True, exist_ok=True)
    grpo_steps = None if steps is None else max(1, round(steps * grpo_share))
    config = _grpo_config(Path(sft["snapshot"]["model"]), sft["data"], grpo_dir, grpo_config_path, grpo_overrides,
                          grpo_steps, seed, sft["max_new_tokens"])
    budget = _budget_callback(None if minutes is None else minutes * grpo_share, grpo_steps, 1, lambda model: {})
    summary = train(config, callbacks=[budget])
    grpo_minutes = budget.stopped_at_min or 0.0
    _, _, report = _predict_and_score(summary, learnability.get("arch", "qwen2_5_vl"), Path(sft["data"]), grpo_dir,
                                      config, sft["max_new_tokens"], max_test_samples, seed, use_bertscore)
    sft_report = json.loads((out_dir / "sft" / "report" / "report.json").read_text(encoding="utf-8"))
    sft_scores = next(iter(sft_report["methods"].values()))
    grpo_scores = next(iter(report["methods"].values()))
    curve = reward_curve(summary["log_history"])
    answers = summary["global_step"] * config.optim.batch_size * config.grpo.num_generations
    result = {
        "benchmark": "learnability-sft-grpo", "machine": describe_machine(), "data": sft["data"],
        "test_samples": report["num_samples"], "budget_minutes": minutes, "budget_steps": steps,
        "grpo_share": grpo_share,
        "sft": _arm(sft_scores, sft["train_minutes"]),
        "sft_grpo": {**_arm(grpo_scores, sft["snapshot"]["train_minutes"] + grpo_minutes),
                     "sft_minutes": sft["snapshot"]["train_minutes"], "sft_steps": sft["snapshot"]["step"],
                     "grpo_minutes": round(grpo_minutes, 2), "grpo_steps": summary["global_step"]},
        "grpo_throughput": {"prompts_per_s": round(summary["global_step"] * config.optim.batch_size
                                                   / max(grpo_minutes * 60, 1e-9), 3),
                            "generations_per_prompt": config.grpo.num_generations,
                            "answers_per_s": round(answers / max(grpo_minutes * 60, 1e-9), 3)},
        "grpo_reward_weights": config.grpo.weights(), "grpo_curve": curve,
        "plot": str(out_dir / "grpo_curve.png"),
        "reports": {"sft": str(out_dir / "sft" / "report" / "report.md"),
                    "sft_grpo": str(grpo_dir / "report" / "report.md")},
        "predictions": {"sft": str(out_dir / "sft" / "preds"), "sft_grpo": str(grpo_dir / "preds")}}
    if curve:
        _plot_curve(curve, out_dir / "grpo_curve.png")
    atomic_write_text(out_dir / "learnability_sft_grpo.json", json.dumps(result, indent=1))
    return result


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def run_sft_grpo_bench(*, as_json: bool, **kwargs) -> int:
    result = run_sft_grpo(**kwargs)
    sft, both = result["sft"], result["sft_grpo"]
    lines = [f"test ({result['test_samples']} samples), the same data and budget "
             + (f"({result['budget_minutes']:g} min" if result["budget_minutes"] else f"({result['budget_steps']} steps")
             + f", GRPO share {result['grpo_share']:g}):"]
    for name, arm in (("SFT alone", sft), ("SFT + GRPO", both)):
        lines.append(f"  {name:11s} accuracy {arm['accuracy']:.3f}, macro F1 {arm['macro_f1']:.3f}, fact precision "
                     f"{_fmt(arm['fact_precision'])}, fact recall {_fmt(arm['fact_recall'])} "
                     f"({arm['train_minutes']} training minutes)")
    throughput = result["grpo_throughput"]
    lines.append(f"GRPO: {both['grpo_steps']} steps in {both['grpo_minutes']} min after {both['sft_steps']} SFT steps; "
                 f"{throughput['prompts_per_s']} prompts/s x {throughput['generations_per_prompt']} answers each "
                 f"({throughput['answers_per_s']} answers/s); reward curve: {result['plot']}")
    return print_bench_report(result, lines, as_json=as_json)
