"""The paper's table layout for our numbers: rows are methods (or input variants), columns Scene
Understanding (ROUGE-1 / ROUGE-2 / ROUGE-L / BERTScore, and our fact precision / recall) | Motion Risk Prediction (accuracy / macro
recall / macro F1), in percent.

Reference rows from the DriveMRP paper (arXiv 2507.02948) are *quoted*, never measured here, and only the
figures its text states are filled: the abstract gives the fine-tuned DriveMRP-Agent's accuracy (88.03)
and ROUGE-1 F1 (69.08) on DriveMRP-10K, and the base model's accuracy (27.13). Every other cell of a
quoted row is left empty rather than guessed.
"""

from __future__ import annotations

COLUMNS = (("rouge1", "ROUGE-1"), ("rouge2", "ROUGE-2"), ("rougeL", "ROUGE-L"), ("bertscore", "BERTScore"),
           ("fact_precision", "Fact precision"), ("fact_recall", "Fact recall"),
           ("accuracy", "Accuracy"), ("macro_recall", "Recall"), ("macro_f1", "F1"))
# ``drivemrp eval`` keeps these as fractions (report.json); the table shows every figure in percent.
FRACTION_KEYS = ("fact_precision", "fact_recall")

PAPER_SOURCE = "DriveMRP paper, arXiv 2507.02948, abstract"
PAPER_ROWS = {
    "fine-tuned": {"label": "DriveMRP-Agent, fine-tuned on DriveMRP-10K", "rouge1": 69.08, "accuracy": 88.03},
    "zero-shot": {"label": "its base model, zero-shot", "accuracy": 27.13},
}


def _cell(value) -> str:
    return "" if value is None else f"{value:.2f}"


def markdown_table(rows: list[dict], *, first_column: str, quoted: list[dict] = ()) -> str:
    """``rows``: dicts with ``name`` and the metric keys of :data:`COLUMNS` (percent). ``quoted``: the paper's
    rows (``label`` and whatever figures it states), marked as quoted."""
    header = f"| {first_column} | " + " | ".join(title for _, title in COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 1)]
    for row in rows:
        lines.append(f"| {row['name']} | " + " | ".join(_cell(row.get(key)) for key, _ in COLUMNS) + " |")
    for row in quoted:
        lines.append(f"| *{row['label']} (quoted from the paper, not measured here)* | "
                     + " | ".join(_cell(row.get(key)) for key, _ in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def metric_row(name: str, scores: dict) -> dict:
    """One table row from ``drivemrp eval``'s per-method scores."""
    row = {"name": name, **{key: scores.get(key) for key, _ in COLUMNS}}
    for key in FRACTION_KEYS:
        row[key] = None if row[key] is None else 100 * row[key]
    return row


def paired_difference(correct_a, correct_b) -> tuple[float, float]:
    """Accuracy of A minus B on the same samples and the difference's standard error, in percent.

    ``correct_a``, ``correct_b``: (N,) bool, whether each method got sample i right. The samples are shared,
    so the difference is read per sample (d_i in {-1, 0, 1}): its mean and std(d) / sqrt(N), far tighter
    than two independent accuracies' errors where the methods agree on most samples.
    """
    import numpy as np

    d = np.asarray(correct_a, np.float64) - np.asarray(correct_b, np.float64)
    if d.size < 2:
        return 100.0 * float(d.mean()) if d.size else 0.0, float("inf")
    return 100.0 * float(d.mean()), 100.0 * float(d.std(ddof=1) / np.sqrt(d.size))


def ordering_sentence(correct: dict[str, list[bool]], *, separated_at_se: float = 2.0) -> str:
    """What the accuracies order and what they separate: ``correct`` maps a row's name to its per-sample
    correctness (the same samples, in the same order, for every row).

    Rows are ordered by accuracy; each neighbouring pair is called separated when the paired difference
    exceeds ``separated_at_se`` standard errors (about a 95 % two-sided test), otherwise within noise. The
    error is the test sample's only: training the same setting again moves a small model by more.
    """
    import numpy as np

    accuracy = {name: 100 * float(np.mean(values)) for name, values in correct.items()}
    order = sorted(correct, key=lambda name: -accuracy[name])
    ranking = f"{order[0]} ({accuracy[order[0]]:.1f})" if order else ""
    steps = []
    for upper, lower in zip(order, order[1:]):
        # equal accuracies are written as such, not as an order
        ranking += f" {'=' if np.isclose(accuracy[upper], accuracy[lower]) else '>'} {lower} ({accuracy[lower]:.1f})"
        diff, se = paired_difference(correct[upper], correct[lower])
        verdict = "separated" if abs(diff) > separated_at_se * se else "within noise"
        steps.append(f"{upper} over {lower}: {diff:+.1f} points, paired standard error {se:.1f} ({verdict})")
    n = len(next(iter(correct.values()))) if correct else 0
    return (f"Ordering by accuracy on the same {n} samples: {ranking}.\n\n"
            + "".join(f"- {step}\n" for step in steps)
            + ("\nThe errors are over the test samples: how surely these trained models differ, not how a new "
               "training run would fall.\n" if steps else ""))
