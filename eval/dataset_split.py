"""Read one split of a DriveMRP dataset folder: the reference answers and labels per sample.

Layout (DESIGN.md): ``<data>/<split>.jsonl`` lists the samples (one JSON object
per line with an ``id``); ``<data>/<split>/<id>/caption.txt`` holds the
reference answer, ``trajectory.json`` its ``label`` (and ``labels``: every
rule's flag), ``bev.png`` / ``front_view.png`` the images.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    sample_id: str
    caption: str
    label: str
    flags: dict
    folder: Path

    @property
    def images(self) -> list[Path]:
        return [path for path in (self.folder / "bev.png", self.folder / "front_view.png") if path.exists()]


def read_split(data_dir: str | Path, split: str) -> list[ReferenceSample]:
    data_dir = Path(data_dir)
    index = data_dir / f"{split}.jsonl"
    if not index.is_file():
        raise DriveMRPError(f"{index}: split index not found (expected one JSON object per sample with an 'id')")
    samples = []
    for number, line in enumerate(index.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            sample_id = json.loads(line)["id"]
        except (json.JSONDecodeError, KeyError, TypeError):
            raise DriveMRPError(f"{index}:{number}: expected a JSON object with an 'id'") from None
        folder = data_dir / split / str(sample_id)
        try:
            caption = (folder / "caption.txt").read_text(encoding="utf-8")
            trajectory = json.loads((folder / "trajectory.json").read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise DriveMRPError(f"{exc.filename}: missing for sample '{sample_id}' listed in {index}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DriveMRPError(f"{folder / 'trajectory.json'}: unreadable ({exc})") from None
        label = trajectory.get("label")
        if label not in LABELS_IN_ORDER:
            raise DriveMRPError(f"{folder / 'trajectory.json'}: field 'label' is {label!r}, expected one of "
                                f"{', '.join(LABELS_IN_ORDER)}")
        samples.append(ReferenceSample(str(sample_id), caption, label, dict(trajectory.get("labels") or {}), folder))
    if not samples:
        raise DriveMRPError(f"{index}: no samples")
    return samples
