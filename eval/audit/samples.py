"""The audit's view of a dataset folder: every sample's split, labels, features and ego motion.

Reads each split's index and each sample's ``trajectory.json`` through the dataset format's safe paths
(:mod:`drivemrp.dataset_format`); nothing else.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from drivemrp.dataset_format import (BEV_IMAGE, FRONT_VIEW_IMAGE, METADATA_FILE, SPLITS, TRAJECTORY_FILE,
                                     iter_jsonl_records, sample_folder, split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER


@dataclasses.dataclass(frozen=True)
class AuditSample:
    sample_id: str
    split: str
    folder: Path
    label: str
    flags: dict[str, bool]               # every rule's verdict by label name
    features: dict[str, float]
    waypoints_m: np.ndarray              # (F, 2) ego frame at t0
    speed_mps: np.ndarray                # (F,)
    has_front_view: bool
    bev_frame: dict | None = None        # the renderer's fitted frame, where the record carries one
    transplanted_from: str | None = None  # a transplanted twin: the label its path had on the scene it was drawn on
    label_at_constant_velocity: str | None = None  # the label with road users kept at their t0 velocity, if recorded
    collision_partner: dict | None = None  # the road user a collision sample hits, at t0: type, speed_mps, x_m, y_m

    @property
    def bev_path(self) -> Path:
        return self.folder / BEV_IMAGE

    @property
    def front_path(self) -> Path:
        return self.folder / FRONT_VIEW_IMAGE


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_metadata(data_dir: Path) -> dict:
    path = data_dir / METADATA_FILE
    try:
        metadata = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DriveMRPError(f"{path}: not found; audit a dataset folder made by 'drivemrp synth'") from None
    except (OSError, ValueError) as exc:
        raise DriveMRPError(f"{path}: unreadable ({exc})") from None
    bev = (metadata.get("config") or {}).get("bev") if isinstance(metadata, dict) else None
    if not isinstance(bev, dict):
        raise DriveMRPError(f"{path}: field 'config.bev' missing; expected the render settings 'drivemrp synth' "
                            f"writes there (the audit measures the pictures against them)")
    return metadata


def check_pictures(samples: list[AuditSample]) -> None:
    """Every picture the audit reads is there and is a PNG, checked before any long work starts; one line
    naming the first bad file and how many samples have one."""
    bad = []
    for sample in samples:
        for path in (sample.bev_path, sample.front_path if sample.has_front_view else None):
            if path is None:
                continue
            try:
                with path.open("rb") as handle:
                    ok = handle.read(len(PNG_SIGNATURE)) == PNG_SIGNATURE
                problem = None if ok else "not a PNG file"
            except FileNotFoundError:
                problem = "missing"
            except OSError as exc:
                problem = f"unreadable ({exc.strerror or exc})"
            if problem:
                bad.append((path, problem, sample.sample_id))
                break
    if bad:
        path, problem, sample_id = bad[0]
        more = f" ({len(bad) - 1} more samples have a missing or bad picture)" if len(bad) > 1 else ""
        raise DriveMRPError(f"{path}: {problem}, for sample '{sample_id}'{more}; the audit reads every picture")


def _collision_partner(data: dict) -> dict | None:
    """The hit road user as the record's collision rule states it at t0 (``rules.collision.collision_agent``)."""
    agent = ((data.get("rules") or {}).get("collision") or {}).get("collision_agent")
    if not isinstance(agent, dict):
        return None
    partner = {k: float(agent[k]) for k in ("speed_mps", "x_m", "y_m") if isinstance(agent.get(k), (int, float))}
    return {**partner, "type": agent["type"]} if isinstance(agent.get("type"), str) else partner


def read_samples(data_dir: str | Path) -> list[AuditSample]:
    """Every sample of every split, in split-file order."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DriveMRPError(f"{data_dir}: dataset folder not found")
    samples = []
    for split in SPLITS:
        index = split_index_path(data_dir, split)
        if not index.is_file():
            continue
        for number, record in iter_jsonl_records(index):
            where = f"{index}:{number}"
            folder = sample_folder(data_dir, split, record.get("id"), where=where)
            path = folder / TRAJECTORY_FILE
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
                trajectory = data["trajectory"]
                waypoints = np.asarray(trajectory["waypoints_m"], np.float64).reshape(-1, 2)
                speed = np.asarray(trajectory["speed_mps"], np.float64)
                label = data["label"]
            except FileNotFoundError:
                raise DriveMRPError(f"{path}: missing for sample listed in {where}") from None
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise DriveMRPError(f"{path}: not a sample record ({type(exc).__name__}: {exc})") from None
            if label not in LABELS_IN_ORDER:
                raise DriveMRPError(f"{path}: field 'label' is {label!r}, expected one of {', '.join(LABELS_IN_ORDER)}")
            samples.append(AuditSample(sample_id=str(record["id"]), split=split, folder=folder, label=label,
                                       flags={k: bool(v) for k, v in (data.get("labels") or {}).items()},
                                       features={k: float(v) for k, v in (data.get("features") or {}).items()
                                                 if v is not None},
                                       waypoints_m=waypoints, speed_mps=speed,
                                       has_front_view=data.get("front_view") is not None,
                                       bev_frame=data.get("bev_frame"),
                                       transplanted_from=(data.get("transplanted_from") or {}).get("label"),
                                       label_at_constant_velocity=data.get("label_at_constant_velocity"),
                                       collision_partner=_collision_partner(data) if label == "collision" else None))
    if not samples:
        raise DriveMRPError(f"{data_dir}: no samples in the split files")
    return samples
