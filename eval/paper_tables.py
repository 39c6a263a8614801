"""The paper's table layout for our numbers: rows are methods (or input variants), columns Scene
Understanding (ROUGE-1 / ROUGE-2 / ROUGE-L / BERTScore) | Motion Risk Prediction (accuracy / macro
recall / macro F1), in percent.

Reference rows from the DriveMRP paper (arXiv 2507.02948) are *quoted*, never measured here, and only the
figures its text states are filled: the abstract gives the fine-tuned DriveMRP-Agent's accuracy (88.03)
and ROUGE-1 F1 (69.08) on DriveMRP-10K, and the base model's accuracy (27.13). Every other cell of a
quoted row is left empty rather than guessed.
"""

from __future__ import annotations

COLUMNS = (("rouge1", "ROUGE-1"), ("rouge2", "ROUGE-2"), ("rougeL", "ROUGE-L"), ("bertscore", "BERTScore"),
           ("accuracy", "Accuracy"), ("macro_recall", "Recall"), ("macro_f1", "F1"))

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
    return {"name": name, **{key: scores.get(key) for key, _ in COLUMNS}}
