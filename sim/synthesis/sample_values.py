"""The sim -> render record: every value the simulator hands on per kept sample, declared once.

A :class:`~drivemrp.sim.synthesis.kernel.SynthBatch` carries these as columns (``arrays``, one array per
dotted name with a leading sample axis N, trajectories ``(N, F)``): the selection works on columns. The
render stage reads one sample as a :class:`SynthSample`, a typed record with one group per rule, so no
string key can be misspelt or go missing silently. :func:`check_sample_arrays` holds any batch (made now
or read from a file) to the declaration.

Step indices (``*_step``) are kept as the rules define them: collision and drivable-area steps index the
future poses (0 = the first pose after t0); a line crossing's step indexes t0 and the future poses
together. Times for people come from the time grid (``render.sample_record.event_time_s``).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import get_type_hints

import numpy as np


@dataclasses.dataclass(frozen=True)
class CollisionValues:
    collision: bool                  # a contact of a labelled class (rules.collision_label_classes)
    any_contact: bool                # any footprint within the margin of an agent box, labelled or not
    collision_class: int             # CollisionClass of the reported contact (the first labelled, else the first)
    ego_multi_lane: bool             # the ego in several lanes or off the drivable area at that contact
    min_distance_m: float            # closest ego footprint -> agent box distance over the horizon
    closest_agent: int               # agent slot, -1 none
    closest_step: int                # future-pose index of the closest approach, -1 none
    closest_track_id: int
    collision_agent: int             # agent slot of the reported contact, -1 none
    collision_track_id: int
    first_collision_step: int        # future-pose index of the reported contact, -1 none
    prefilter_saturated: bool        # the distance pre-filter could not vouch for the verdict


@dataclasses.dataclass(frozen=True)
class LongitudinalValues:
    abnormal_acceleration: bool
    abnormal_deceleration: bool
    accel_over_s: float              # longest run above the acceleration threshold
    decel_over_s: float
    accel_start_step: int
    decel_start_step: int
    peak_accel_mps2: float
    peak_decel_mps2: float


@dataclasses.dataclass(frozen=True)
class LineValues:
    crossed: bool
    crossed_line_type: int           # LineType, -1 none
    first_cross_step: int            # index into t0 + future poses (the pose where the crossing ends), -1 none


@dataclasses.dataclass(frozen=True)
class DrivableValues:
    departed: bool
    max_departure_m: float
    first_departure_step: int        # future-pose index, -1 none


@dataclasses.dataclass(frozen=True)
class FeasibilityValues:
    max_abs_accel_mps2: float
    max_curvature_per_m: float
    max_jerk_mps3: float


@dataclasses.dataclass(frozen=True)
class FeatureValues:
    distance_travelled_m: float
    final_lateral_offset_m: float
    heading_change_rad: float
    max_lateral_offset_m: float
    speed_final_mps: float
    speed_initial_mps: float
    speed_max_mps: float
    speed_min_mps: float


@dataclasses.dataclass(frozen=True)
class TrajectoryValues:
    """Rear-axle poses after t0, each ``(F,)`` on the batch's ``future_time_s``."""

    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    speed_mps: np.ndarray
    accel_lon_mps2: np.ndarray
    accel_lat_mps2: np.ndarray
    jerk_lon_mps3: np.ndarray
    curvature_per_m: np.ndarray


@dataclasses.dataclass(frozen=True)
class SynthSample:
    """One kept candidate: what it is, its label, every rule's values, its features and its trajectory."""

    scene_index: int                 # into the batch's scenes
    candidate_index: int             # into the scene's candidates (sample ids use it)
    intent: int                      # RiskLabel the candidate was drawn for
    label: int                       # RiskLabel the rules gave (the primary one)
    flags: np.ndarray                # (5,) bool, every rule's verdict by RiskLabel
    feasible: bool
    infeasible_reason: int
    logged_future: bool              # the ego's logged future, not a synthesized candidate
    target_ok: bool
    target_agent: int
    target_time_s: float
    collision: CollisionValues
    longitudinal: LongitudinalValues
    line: LineValues
    drivable: DrivableValues
    feasibility: FeasibilityValues
    feature: FeatureValues
    trajectory: TrajectoryValues

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], index: int) -> "SynthSample":
        """Sample ``index`` of a batch's columns."""
        def build(record_cls, prefix: str):
            values = {}
            for name, kind, nested in _fields(record_cls):
                if nested:
                    values[name] = build(kind, f"{name}.")
                    continue
                value = arrays[prefix + name][index]
                values[name] = value if kind is np.ndarray else kind(value)
            return record_cls(**values)

        return build(cls, "")


@functools.cache
def _fields(record_cls) -> tuple[tuple[str, type, bool], ...]:
    """(name, type, is a nested record) per field; type hints resolved once per class (they are slow)."""
    return tuple((name, kind, dataclasses.is_dataclass(kind)) for name, kind in get_type_hints(record_cls).items())


def declared_fields() -> dict[str, tuple[type, bool]]:
    """``{dotted name: (python type, per-step array?)}`` of every column a batch must carry."""
    def walk(record_cls, prefix: str) -> dict:
        out = {}
        for name, kind, nested in _fields(record_cls):
            if nested:
                out.update(walk(kind, f"{name}."))
            else:
                out[prefix + name] = (kind, kind is np.ndarray and name != "flags")
        return out

    return walk(SynthSample, "")


_KINDS = {bool: "b", int: "iu", float: "f"}


def check_sample_arrays(arrays: dict[str, np.ndarray], where: str) -> None:
    """Every declared column present with a fitting dtype and one row per sample; nothing undeclared."""
    from drivemrp.errors import DriveMRPError

    fields = declared_fields()
    missing = sorted(set(fields) - set(arrays))
    extra = sorted(set(arrays) - set(fields))
    if missing or extra:
        raise DriveMRPError(f"{where}: sample columns differ from the declaration (missing: {missing or 'none'}; "
                            f"undeclared: {extra or 'none'})")
    rows = {len(v) for v in arrays.values()}
    if len(rows) > 1:
        raise DriveMRPError(f"{where}: sample columns have different lengths {sorted(rows)}")
    for name, (kind, per_step) in fields.items():
        array = arrays[name]
        if kind in _KINDS and array.dtype.kind not in _KINDS[kind]:
            raise DriveMRPError(f"{where}: column '{name}' has dtype {array.dtype}, expected {kind.__name__}")
        if per_step and array.ndim != 2:
            raise DriveMRPError(f"{where}: column '{name}' has shape {array.shape}, expected (samples, steps)")
