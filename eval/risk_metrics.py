"""Motion-risk metrics: accuracy, macro recall and macro F1 over the five labels (x100, as the paper
reports), per-class precision / recall / F1 / support, and the confusion matrix.

An unparseable prediction is its own column of the confusion matrix: it is
wrong for its true class and counts towards no class's precision.
"""

from __future__ import annotations

import numpy as np

from drivemrp.risk_labels import LABELS_IN_ORDER

UNPARSED = "unparsed"


def risk_metrics(true_labels: list[str], predicted: list[str | None]) -> dict:
    from sklearn.metrics import confusion_matrix

    columns = list(LABELS_IN_ORDER) + [UNPARSED]
    y_pred = [p if p is not None else UNPARSED for p in predicted]
    # Rows: true label (five); columns: predicted label (five + unparsed).
    if true_labels:
        matrix = confusion_matrix(true_labels, y_pred, labels=columns)[: len(LABELS_IN_ORDER)]
    else:  # an empty split: scikit-learn refuses empty input; every count is 0
        matrix = np.zeros((len(LABELS_IN_ORDER), len(columns)), np.int64)
    correct = np.diag(matrix[:, : len(LABELS_IN_ORDER)])
    support = matrix.sum(1)
    predicted_count = matrix[:, : len(LABELS_IN_ORDER)].sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = np.where(support > 0, correct / support, 0.0)
        precision = np.where(predicted_count > 0, correct / predicted_count, 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    total = max(int(support.sum()), 1)
    # Macro averages over all five labels (a label with nothing to score counts 0), as scikit-learn's
    # average="macro" with labels=the five and zero_division=0.
    return {"accuracy": 100.0 * correct.sum() / total,
            "macro_recall": 100.0 * float(recall.mean()),
            "macro_f1": 100.0 * float(f1.mean()),
            "unparsed": int(matrix[:, -1].sum()),
            "per_class": {label: {"precision": 100 * float(precision[i]), "recall": 100 * float(recall[i]),
                                  "f1": 100 * float(f1[i]), "support": int(support[i])}
                          for i, label in enumerate(LABELS_IN_ORDER)},
            "confusion": {"rows_true": list(LABELS_IN_ORDER), "columns_predicted": columns,
                          "matrix": matrix.tolist()}}
