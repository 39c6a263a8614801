"""``drivemrp experiment ablation``: the input variants of the paper's Table 4, trained and scored alike.

Each variant trains the same model with the same train config and budget, changing only the inputs, then
predicts the test split; ``drivemrp eval`` scores every variant and the majority and random baselines on the
same samples and the table is written in the paper's layout (``ablation.md``, ``ablation.json``) with the
paper's quoted reference row beside ours, the ordering the accuracies show (paired differences and their
standard errors: which neighbours the numbers separate) and a bar plot (``ablation.png``).

Variants (``inputs.*`` of the train config):
- ``bev_front_no_projection``: the BEV (trajectory drawn) and the front view without the projected path;
- ``front_projection``: the front view with the projected path only;
- ``bev_front_projection``: all three (the paper's DriveMRP-Agent input);
- ``waypoints_text``: the trajectory as numbers in the prompt, on trajectory-free images.

Resumable: a finished variant (``VARIANT/done.json`` for the same model, data, config and budget) is not
redone; an interrupted one resumes its training from the last checkpoint and its predictions where they
stop.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.config import config_to_dict
from drivemrp.errors import DriveMRPError
from drivemrp.eval.paper_tables import PAPER_ROWS, PAPER_SOURCE, markdown_table, metric_row, ordering_sentence
from drivemrp.vlm.inputs import InputConfig

VARIANTS: dict[str, dict] = {
    "bev_front_no_projection": {"bev": True, "front_view": True, "trajectory": "drawing",
                                "front_view_projection": False},
    "front_projection": {"bev": False, "front_view": True, "trajectory": "drawing"},
    "bev_front_projection": {"bev": True, "front_view": True, "trajectory": "drawing"},
    "waypoints_text": {"bev": True, "front_view": True, "trajectory": "waypoints"},
}
VARIANT_TITLES = {
    "bev_front_no_projection": "BEV + front view (no projection)",
    "front_projection": "front view + projection",
    "bev_front_projection": "BEV + front view + projection",
    "waypoints_text": "BEV + front view, waypoints as text",
}
# Scored on the same samples beside the variants (eval's baselines).
BASELINE_ROWS = {"majority": "majority baseline", "random": "random baseline"}


def _variant_config(base, variant: str, out_dir: Path):
    # replace() runs InputConfig's own checks on the variant's switches
    return dataclasses.replace(base, inputs=dataclasses.replace(base.inputs, **VARIANTS[variant]),
                               output_dir=str(out_dir / variant / "train"), resume=True)


def run_ablation(*, config, out_dir: Path, variants: list[str], max_test_samples: int | None,
                 use_bertscore: bool = True, progress: bool = True) -> dict:
    """Train, predict and score each variant of ``config`` (a TrainConfig: model, data, budget)."""
    from drivemrp.eval.report import evaluate
    from drivemrp.vlm.predict import predict_split
    from drivemrp.vlm.train import train

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise DriveMRPError(f"--variant {unknown[0]}: expected one of {', '.join(VARIANTS)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    finished: dict[str, dict] = {}
    for variant in variants:
        variant_config = _variant_config(config, variant, out_dir)
        done_path = out_dir / variant / "done.json"
        fingerprint = {"config": config_to_dict(variant_config), "max_test_samples": max_test_samples}
        if done_path.is_file():
            done = json.loads(done_path.read_text(encoding="utf-8"))
            if done.get("fingerprint") == fingerprint:
                finished[variant] = done
                print(f"{variant}: done before, kept ({done['predictions']})")
                continue
            raise DriveMRPError(f"{done_path}: made with another model, data, config or budget; use another --out "
                                f"or remove {out_dir / variant}")
        print(f"{variant}: training ({VARIANT_TITLES[variant]})")
        summary = train(variant_config)
        predictions = out_dir / variant / "predictions.jsonl"
        predict_split(summary["predict_model"], variant_config.data, "test", predictions,
                      adapter=summary["adapter"], inputs=variant_config.inputs, batch_size=8,
                      max_samples=max_test_samples, progress=progress)
        done = {"variant": variant, "fingerprint": fingerprint, "predictions": str(predictions),
                "train_loss": summary["train_loss"], "global_step": summary["global_step"],
                "tokens_per_image": summary["tokens_per_image"]}
        atomic_write_text(done_path, json.dumps(done, indent=1))
        finished[variant] = done
    # Every variant on the same samples: the first --max-test-samples of the test split (predict's order), and
    # the majority and random baselines on them, so the table says where "learned nothing" lies.
    from drivemrp.dataset_format import iter_jsonl_records, split_index_path
    from drivemrp.eval.baselines import baseline_predictions, write_predictions
    from drivemrp.eval.split_view import split_view

    test_ids = [record["id"] for _, record in iter_jsonl_records(split_index_path(config.data, "test"))]
    scored = split_view(Path(config.data), "test", set(test_ids[:max_test_samples] if max_test_samples else test_ids),
                        out_dir / "scored")
    baseline_paths = []
    for kind in BASELINE_ROWS:
        baseline_paths.append(out_dir / "baselines" / f"{kind}.jsonl")
        write_predictions(baseline_predictions(kind, scored, "test", seed=config.seed), baseline_paths[-1])
    report = evaluate([finished[v]["predictions"] for v in variants] + baseline_paths, scored, "test",
                      out_dir / "report", use_bertscore=use_bertscore)
    titles = [VARIANT_TITLES[v] for v in variants] + list(BASELINE_ROWS.values())
    scores = list(report["methods"].values())
    rows = [metric_row(title, method) for title, method in zip(titles, scores)]
    correct = {title: [s["predicted"] == s["label"] for s in method["per_sample"]]
               for title, method in zip(titles, scores)}
    minutes = {v: _train_minutes(out_dir / v / "train") for v in variants}
    result = {"variants": variants, "rows": rows[:len(variants)], "baselines": rows[len(variants):],
              "model": config.model, "data": config.data, "mode": config.mode,
              "quoted": {"source": PAPER_SOURCE, "rows": [PAPER_ROWS["fine-tuned"]]},
              "steps": {v: finished[v]["global_step"] for v in variants}, "train_minutes": minutes,
              "tokens_per_image": {v: finished[v].get("tokens_per_image") for v in variants},
              "ordering": ordering_sentence(correct), "plot": str(out_dir / "ablation.png")}
    _plot(rows, len(variants), report["num_samples"], out_dir / "ablation.png")
    atomic_write_text(out_dir / "ablation.md", _markdown(result, config, report["num_samples"]))
    atomic_write_text(out_dir / "ablation.json", json.dumps(result, indent=1))
    return result


def _train_minutes(train_dir: Path) -> float | None:
    """The variant's training wall clock from its train summary (None if the summary is gone)."""
    try:
        summary = json.loads((train_dir / "train_summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    seconds = (summary.get("speed") or {}).get("train_runtime_s")
    return None if seconds is None else round(seconds / 60.0, 1)


def _markdown(result: dict, config, num_samples: int) -> str:
    table = markdown_table(result["rows"] + result["baselines"], first_column="inputs",
                           quoted=[PAPER_ROWS["fine-tuned"]])
    budget = "; ".join(f"{VARIANT_TITLES[v]}: {result['steps'][v]:,} steps"
                       + (f", {result['train_minutes'][v]} min" if result["train_minutes"].get(v) is not None else "")
                       for v in result["variants"])
    return (f"# Input ablation (the paper's Table 4 layout)\n\nModel `{config.model}` (mode {config.mode}), data "
            f"`{config.data}`, the same train config for every variant ({budget}); test split, {num_samples} "
            f"samples; the baselines scored on the same samples. Percent.\n\n{table}\n{result['ordering']}\n"
            f"Quoted row: {PAPER_SOURCE} (the paper's full-input model on its own data and a 7B model; cells the "
            f"text does not state are empty).\n\n![accuracy and macro F1 per variant](ablation.png)\n")


def _plot(rows: list[dict], num_variants: int, num_samples: int, path: Path) -> None:
    """Accuracy and macro F1 per variant as bars, the baselines greyed beside them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(rows), 3.6))
    for offset, key, colour in ((-0.2, "accuracy", "tab:blue"), (0.2, "macro_f1", "tab:orange")):
        values = [row.get(key) or 0.0 for row in rows]
        bars = ax.bar(x + offset, values, 0.4, label={"accuracy": "accuracy", "macro_f1": "macro F1"}[key],
                      color=[colour] * num_variants + ["lightgrey"] * (len(rows) - num_variants),
                      edgecolor=colour)
        ax.bar_label(bars, fmt="%.1f", fontsize=7)
    ax.set_xticks(x, [row["name"].replace(" + ", " +\n").replace(", ", ",\n") for row in rows], fontsize=7)
    ax.set_ylabel("percent")
    ax.set_ylim(0, 100)
    ax.set_title(f"Input ablation, {num_samples} test samples (grey: baselines)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
