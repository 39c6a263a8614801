"""Risk-rule thresholds (``configs/rules.yaml``), anchored on nuPlan's comfort and compliance metrics.

The rule kernels of the simulator read these; captions and reports quote them.
"""

from __future__ import annotations

import dataclasses

from drivemrp.config import setting


@dataclasses.dataclass(frozen=True)
class RulesConfig:
    collision_margin_m: float = setting(0.3, min=0.0, max=5.0,
                                        doc="ego footprint within this distance of an agent box = contact")
    collision_label_classes: tuple[str, ...] = setting(
        ("stopped_track", "active_front", "active_lateral_multi_lane"),
        doc="contact classes (nuPlan's, see sim/rules/collision_class.py) that make the collision label; "
            "the default is nuPlan's at-fault set: being rear-ended or hit while stopped is not the plan's "
            "collision")
    max_longitudinal_accel_mps2: float = setting(2.40, min=0.1, max=10.0, doc="nuPlan ego_lon_acceleration max")
    min_longitudinal_accel_mps2: float = setting(-4.05, min=-20.0, max=-0.1, doc="nuPlan ego_lon_acceleration min")
    accel_min_duration_s: float = setting(0.5, min=0.0, max=3.0, doc="sustained at least this long")
    drivable_tolerance_m: float = setting(0.3, min=0.0, max=3.0, doc="allowed departure from the drivable area")
    illegal_line_types: tuple[str, ...] = setting(("solid", "double_solid", "road_edge"),
                                                  doc="line types whose crossing is illegal")
    feasible_max_accel_mps2: float = setting(8.0, min=0.1, max=30.0)
    feasible_max_jerk_mps3: float = setting(25.0, min=0.1, max=200.0)
    feasible_max_curvature_per_m: float = setting(0.3, min=0.01, max=5.0)
    allow_reversing: bool = setting(False)

    def __post_init__(self):
        from drivemrp.sim.rules.collision_class import LABEL_CLASS_CHOICES

        unknown_classes = set(self.collision_label_classes) - set(LABEL_CLASS_CHOICES)
        if unknown_classes:
            raise ValueError(f"collision_label_classes: unknown {sorted(unknown_classes)}; expected some of "
                             f"{list(LABEL_CLASS_CHOICES)}")
        known = {"virtual", "dashed", "solid", "double_solid", "road_edge", "stop_line"}
        unknown = set(self.illegal_line_types) - known
        if unknown:
            raise ValueError(f"illegal_line_types: unknown {sorted(unknown)}; expected some of {sorted(known)}")
