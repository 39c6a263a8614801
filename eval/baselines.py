"""Baseline predictors that write predictions JSONL like a model would: a floor and a ceiling for
every report.

- ``rules``: the simulator's rule verdicts stored with each sample (``trajectory.json`` ``labels``),
  turned into the primary label by the shared priority: the upper bound on synthetic data.
- ``majority``: always the most frequent label of the train split (of the scored split if there is none).
- ``random``: a seeded uniform draw over the five labels.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.eval.dataset_split import read_split
from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER, primary_from_flags

BASELINES = ("rules", "majority", "random")


def _answer(label: str) -> str:
    return ("#Scene description: not described by this baseline.\n"
            "#Trajectory analysis: not analysed by this baseline.\n"
            f"#Trajectory risk: {LABEL_WORDS[label]}")


def baseline_predictions(kind: str, data_dir: str | Path, split: str, *, seed: int = 0) -> list[dict]:
    samples = read_split(data_dir, split)
    if kind == "rules":
        labels = []
        for sample in samples:
            if not sample.flags:
                raise DriveMRPError(f"{sample.folder / 'trajectory.json'}: no 'labels' (rule flags) to run the "
                                    f"rules baseline on")
            labels.append(primary_from_flags(sample.flags))
    elif kind == "majority":
        try:
            source = read_split(data_dir, "train")
        except DriveMRPError:
            source = samples
        majority = Counter(s.label for s in source).most_common(1)[0][0]
        labels = [majority] * len(samples)
    elif kind == "random":
        rng = np.random.default_rng(seed)
        labels = [LABELS_IN_ORDER[i] for i in rng.integers(0, len(LABELS_IN_ORDER), len(samples))]
    else:
        raise DriveMRPError(f"baseline '{kind}': expected one of {', '.join(BASELINES)}")
    return [{"id": s.sample_id, "text": _answer(label), "model": f"baseline-{kind}"} for s, label in zip(samples, labels)]


def write_predictions(records: list[dict], path: str | Path) -> None:
    atomic_write_text(path, "".join(json.dumps(record) + "\n" for record in records))
