"""Read one split of a DriveMRP dataset folder: the reference answers and labels per sample.

Layout (docs/reference/dataset-format.md): ``<data>/<split>.jsonl`` lists the samples (one JSON object
per line with an ``id``); ``<data>/<split>/<id>/caption.txt`` holds the
reference answer, ``trajectory.json`` its ``label`` (and ``labels``: every
rule's flag), ``bev.png`` / ``front_view.png`` the images.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from drivemrp.dataset_format import (BEV_IMAGE, CAPTION_FILE, FRONT_VIEW_IMAGE, TRAJECTORY_FILE, iter_jsonl_records,
                                     sample_folder, split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    sample_id: str
    caption: str
    label: str
    flags: dict
    folder: Path
    record: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)  # trajectory.json

    @property
    def images(self) -> list[Path]:
        return [path for path in (self.folder / BEV_IMAGE, self.folder / FRONT_VIEW_IMAGE) if path.exists()]


def read_split(data_dir: str | Path, split: str) -> list[ReferenceSample]:
    data_dir = Path(data_dir)
    try:
        index = split_index_path(data_dir, split)
    except ValueError as exc:
        raise DriveMRPError(f"{data_dir}: {exc}") from None
    if not index.is_file():
        raise DriveMRPError(f"{index}: split index not found (expected one JSON object per sample with an 'id')")
    samples = []
    for number, record in iter_jsonl_records(index):
        if "id" not in record:
            raise DriveMRPError(f"{index}:{number}: expected a JSON object with an 'id'")
        sample_id = record["id"]
        folder = sample_folder(data_dir, split, sample_id, where=f"{index}:{number}")
        try:
            caption = (folder / CAPTION_FILE).read_text(encoding="utf-8")
            trajectory = json.loads((folder / TRAJECTORY_FILE).read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise DriveMRPError(f"{exc.filename}: missing for sample '{sample_id}' listed in {index}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DriveMRPError(f"{folder / TRAJECTORY_FILE}: unreadable ({exc})") from None
        label = trajectory.get("label")
        if label not in LABELS_IN_ORDER:
            raise DriveMRPError(f"{folder / TRAJECTORY_FILE}: field 'label' is {label!r}, expected one of "
                                f"{', '.join(LABELS_IN_ORDER)}")
        samples.append(ReferenceSample(str(sample_id), caption, label, dict(trajectory.get("labels") or {}), folder,
                                       trajectory))
    if not samples:
        raise DriveMRPError(f"{index}: no samples")
    return samples
