"""Write a small dataset split in the DESIGN layout with templated captions: the input of
``bench eval`` and of the evaluation tests (real datasets come from ``drivemrp synth``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drivemrp.dataset_format import CAPTION_FILE, TRAJECTORY_FILE, split_index_path
from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER

_ROADS = ["a straight two-way road with three lanes", "a curved one-way road with two lanes",
          "a signalised four-way intersection", "a motorway on-ramp merge", "an urban street with parked cars"]
_TRAFFIC = ["light traffic", "dense traffic", "a lead vehicle 18 m ahead", "a pedestrian waiting at the crosswalk",
            "a cyclist on the right", "an oncoming truck"]
_MOTION = {"no_risk": "keeps its lane at a steady {v:.1f} m/s",
           "collision": "closes in on the lead vehicle from {v:.1f} m/s and reaches it at {t:.1f} s",
           "abnormal_acceleration": "speeds up from {v:.1f} to {w:.1f} m/s, peaking at {a:.1f} m/s2",
           "abnormal_deceleration": "brakes from {v:.1f} to {w:.1f} m/s, peaking at -{a:.1f} m/s2",
           "illegal_lane_change": "moves left across the solid line at {v:.1f} m/s"}


def caption_for(label: str, rng: np.random.Generator) -> str:
    v, w, a, t = rng.uniform(3, 25), rng.uniform(0, 30), rng.uniform(2.5, 7), rng.uniform(1, 3)
    return (f"#Scene description: The ego drives on {rng.choice(_ROADS)} with {rng.choice(_TRAFFIC)}.\n"
            f"#Trajectory analysis: The planned trajectory {_MOTION[label].format(v=v, w=w, a=a, t=t)}.\n"
            f"#Trajectory risk: {LABEL_WORDS[label]}")


def write_synthetic_split(data_dir: str | Path, split: str, count: int, *, seed: int = 0) -> list[tuple[str, str]]:
    """Write ``count`` samples; returns (id, label) pairs."""
    rng = np.random.default_rng(seed)
    data_dir = Path(data_dir)
    rows = []
    for i in range(count):
        label = LABELS_IN_ORDER[i % len(LABELS_IN_ORDER)]
        sample_id = f"{split}-{i:06d}"
        folder = data_dir / split / sample_id
        folder.mkdir(parents=True, exist_ok=True)
        (folder / CAPTION_FILE).write_text(caption_for(label, rng), encoding="utf-8")
        flags = {name: name == label for name in LABELS_IN_ORDER}
        (folder / TRAJECTORY_FILE).write_text(json.dumps({"label": label, "labels": flags}), encoding="utf-8")
        rows.append((sample_id, label))
    with split_index_path(data_dir, split).open("w", encoding="utf-8") as handle:
        for sample_id, _ in rows:
            handle.write(json.dumps({"id": sample_id}) + "\n")
    return rows
