"""The dataset as the review sees it: one row per sample with what the queue sorts on and a fingerprint.

A row holds the sample's split, machine label, source, the rule values the doubt bands read and a
fingerprint of its ``trajectory.json`` and ``caption.txt`` bytes. A decision carries the fingerprint
of the sample it was made on, so a sample that changed on disk (the dataset was rebuilt) is never
decided blind: :func:`current_fingerprint` re-reads the two files at decision time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np

from drivemrp.dataset_format import (CAPTION_FILE, METADATA_FILE, SPLITS, TRAJECTORY_FILE, iter_jsonl_records,
                                     sample_file, split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER

# The numeric rule values the queue reads, each (group, key) in trajectory.json's "rules"; NaN where absent.
RULE_VALUE_FIELDS = {
    "min_distance_m": ("collision", "min_distance_m"),
    "peak_accel_mps2": ("longitudinal", "peak_accel_mps2"),
    "accel_over_s": ("longitudinal", "accel_over_s"),
    "peak_decel_mps2": ("longitudinal", "peak_decel_mps2"),
    "decel_over_s": ("longitudinal", "decel_over_s"),
    "max_departure_m": ("drivable", "max_departure_m"),
    "first_cross_time_s": ("line", "first_cross_time_s"),
}


@dataclasses.dataclass
class SampleIndex:
    """Samples in a fixed order (split, then id). Arrays are ``(num_samples,)``."""

    ids: list[str]
    split: np.ndarray          # str
    label: np.ndarray          # str, the machine label
    source: np.ndarray         # str, scene source (procedural, nuplan, av2, ...)
    fingerprint: list[str]
    values: dict[str, np.ndarray]   # RULE_VALUE_FIELDS -> float64, NaN where the rule has no value
    horizon_s: float
    thresholds: dict

    def __len__(self) -> int:
        return len(self.ids)

    def position_of(self) -> dict[str, int]:
        return {sample_id: position for position, sample_id in enumerate(self.ids)}


def fingerprint_bytes(trajectory: bytes, caption: bytes) -> str:
    return hashlib.sha256(trajectory + b"\0" + caption).hexdigest()[:20]


def read_sample_files(data_dir: Path, split: str, sample_id: str, *, where: str) -> tuple[bytes, bytes]:
    """The raw ``trajectory.json`` and ``caption.txt`` of one sample (a one-line error naming the missing file)."""
    try:
        return tuple(sample_file(data_dir, split, sample_id, name, where=where).read_bytes()
                     for name in (TRAJECTORY_FILE, CAPTION_FILE))
    except FileNotFoundError as exc:
        raise DriveMRPError(f"{exc.filename}: missing for sample '{sample_id}' listed in {where}") from None


def current_fingerprint(data_dir: Path, split: str, sample_id: str) -> str | None:
    """The fingerprint of the sample as it is on disk now; None when its files are gone."""
    try:
        return fingerprint_bytes(*read_sample_files(data_dir, split, sample_id, where="the review index"))
    except DriveMRPError:
        return None


def read_metadata(data_dir: Path) -> dict:
    path = data_dir / METADATA_FILE
    try:
        metadata = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: not found; expected a DriveMRP dataset folder (drivemrp synth writes one)") \
            from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DriveMRPError(f"{path}: unreadable ({exc})") from None
    if not isinstance(metadata, dict) or not isinstance(metadata.get("thresholds"), dict):
        raise DriveMRPError(f"{path}: field 'thresholds' missing; expected the rule thresholds the labels used")
    return metadata


def split_files_digest(data_dir: Path) -> str:
    """One digest of the split index files: a rebuilt dataset (new samples, new captions) gets a new one."""
    digest = hashlib.sha256()
    for split in SPLITS:
        path = split_index_path(data_dir, split)
        digest.update(split.encode() + b"\0" + (path.read_bytes() if path.is_file() else b"<absent>") + b"\0")
    return digest.hexdigest()[:20]


def _rule_value(rules: dict, group: str, key: str) -> float:
    value = (rules.get(group) or {}).get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else np.nan


def index_row(trajectory_bytes: bytes, caption_bytes: bytes, *, split: str, sample_id: str, where: str) -> dict:
    """One sample's row from its file bytes."""
    try:
        record = json.loads(trajectory_bytes.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DriveMRPError(f"{where}: {TRAJECTORY_FILE} of '{sample_id}' unreadable ({exc})") from None
    label = record.get("label")
    if label not in LABELS_IN_ORDER:
        raise DriveMRPError(f"{where}: field 'label' of '{sample_id}' is {label!r}, expected one of "
                            f"{', '.join(LABELS_IN_ORDER)}")
    rules = record.get("rules") or {}
    row = {"id": sample_id, "split": split, "label": label,
           "source": str((record.get("scene") or {}).get("source") or "unknown"),
           "fingerprint": fingerprint_bytes(trajectory_bytes, caption_bytes)}
    row.update({name: _rule_value(rules, *path) for name, path in RULE_VALUE_FIELDS.items()})
    return row


def scan_dataset(data_dir: Path, *, progress: bool = False) -> list[dict]:
    """Every sample listed in the split files, as index rows (split order, then file order)."""
    from tqdm import tqdm

    listed = []
    for split in SPLITS:
        path = split_index_path(data_dir, split)
        if path.is_file():
            listed += [(split, record.get("id"), f"{path}:{number}") for number, record in iter_jsonl_records(path)]
    if not listed:
        raise DriveMRPError(f"{data_dir}: no samples (expected train.jsonl / val.jsonl / test.jsonl listing ids)")
    rows, seen = [], set()
    for split, sample_id, where in tqdm(listed, desc="indexing samples", unit="sample", disable=not progress):
        if sample_id in seen:
            raise DriveMRPError(f"{where}: sample id {sample_id!r} listed twice")
        seen.add(sample_id)
        trajectory, caption = read_sample_files(data_dir, split, sample_id, where=where)
        rows.append(index_row(trajectory, caption, split=split, sample_id=sample_id, where=where))
    return rows


def index_from_rows(rows: list[dict], *, horizon_s: float, thresholds: dict) -> SampleIndex:
    return SampleIndex(
        ids=[row["id"] for row in rows], split=np.array([row["split"] for row in rows], dtype=object),
        label=np.array([row["label"] for row in rows], dtype=object),
        source=np.array([row["source"] for row in rows], dtype=object),
        fingerprint=[row["fingerprint"] for row in rows],
        values={name: np.array([row[name] for row in rows], dtype=np.float64) for name in RULE_VALUE_FIELDS},
        horizon_s=float(horizon_s), thresholds=dict(thresholds))
