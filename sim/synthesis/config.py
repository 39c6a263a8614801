"""Settings of risk synthesis (``configs/sim.yaml``); rule thresholds live in ``configs/rules.yaml``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

from drivemrp.config import load_config, section, setting
from drivemrp.sim.rules.config import RulesConfig


@dataclasses.dataclass(frozen=True)
class ReferenceConfig:
    """The ego lane as the Frenet reference line."""

    step_m: float = setting(0.5, min=0.05, max=5.0, doc="uniform sample spacing")
    num_points: int = setting(400, min=16, max=10000, doc="samples (step_m x num_points = its length)")
    behind_m: float = setting(20.0, min=0.0, max=200.0, doc="reference start behind the ego")
    min_ahead_m: float = setting(30.0, min=1.0, max=500.0, doc="a shorter lane ahead of the ego skips the scene")
    max_lateral_offset_m: float = setting(3.0, min=0.1, max=20.0, doc="ego to its lane centre, at most")
    max_heading_offset_rad: float = setting(0.8, min=0.05, max=3.2, doc="ego heading vs its lane, at most")
    join_distance_m: float = setting(1.0, min=0.0, max=10.0,
                                     doc="a lane starting this close to the end of the ego's continues it")
    max_join_turn_rad: float = setting(0.8, min=0.0, max=3.2, doc="and turning at most this much where they meet")
    smoothing_tolerance_m: float = setting(0.05, min=0.0, max=1.0,
                                           doc="smoothing spline residual per centreline point (0 = off)")


@dataclasses.dataclass(frozen=True)
class MapIndexConfig:
    """Per-scene map indexes: the drivable-area distance raster and the line-segment bins."""

    drivable_resolution_m: float = setting(0.2, min=0.02, max=2.0, doc="raster cell size")
    drivable_x_range_m: tuple[float, float] = setting((-20.0, 150.0), ordered=True, doc="raster extent, ego frame")
    drivable_y_range_m: tuple[float, float] = setting((-60.0, 60.0), ordered=True, doc="raster extent, ego frame")
    line_bin_m: float = setting(4.0, min=0.5, max=50.0, doc="arc-length bin of the line-segment index")
    segments_per_bin: int = setting(32, min=1, max=256,
                                    doc="slots per bin of the line-segment index; a scene whose fullest bin "
                                        "needs more doubles them (no reachable segment is left out)")
    line_lateral_reach_m: float = setting(20.0, min=1.0, max=200.0, doc="lines farther from the reference are ignored")
    drivable_edges: int = setting(4096, min=16, max=1_000_000,
                                  doc="edges of the drivable area's boundary kept for exact distances (scoring); a "
                                      "scene with more is scored on the raster alone")


@dataclasses.dataclass(frozen=True)
class CategoryConfig:
    """How candidates of each risk category are drawn (the intent; labels come from the rules)."""

    candidates_per_category: int = setting(64, min=1, max=100000, doc="per scene and category")
    collision_time_s: tuple[float, float] = setting((1.0, 3.0), min=0.1, max=20.0, ordered=True,
                                                    doc="hazard time t* in the horizon")
    collision_max_lateral_m: float = setting(8.0, min=0.5, max=50.0, doc="agents farther across are not targets")
    braking_decel_mps2: tuple[float, float] = setting((4.2, 5.2), min=0.1, max=15.0, ordered=True,
                                                      doc="mean deceleration; the jerk-limited profile peaks at 1.5x")
    braking_duration_s: tuple[float, float] = setting((0.8, 3.0), min=0.1, max=20.0, ordered=True)
    min_braking_speed_mps: float = setting(3.0, min=0.0, max=50.0, doc="slower egos cannot brake hard")
    speedup_accel_mps2: tuple[float, float] = setting((2.6, 4.2), min=0.1, max=15.0, ordered=True,
                                                      doc="mean acceleration; the profile peaks at 1.5x")
    speedup_duration_s: tuple[float, float] = setting((1.0, 3.0), min=0.1, max=20.0, ordered=True)
    max_speed_mps: float = setting(40.0, min=1.0, max=100.0)
    comfort_accel_mps2: tuple[float, float] = setting((-1.2, 0.9), min=-10.0, max=10.0, ordered=True,
                                                      doc="mean acceleration of no-risk speed profiles")
    legal_lane_change_probability: float = setting(0.25, min=0.0, max=1.0,
                                                   doc="no-risk candidates that change lanes over a dashed line")
    lane_change_duration_s: tuple[float, float] = setting((1.8, 3.0), min=0.5, max=20.0, ordered=True)
    beyond_line_m: tuple[float, float] = setting((0.8, 2.2), min=0.0, max=20.0, ordered=True,
                                                 doc="illegal lane changes end this far past the line")
    lane_keep_duration_s: tuple[float, float] = setting((2.0, 3.0), min=0.5, max=20.0, ordered=True)
    min_lateral_move_speed_mps: float = setting(3.0, min=0.0, max=50.0,
                                                doc="lane changes from slower speeds first speed up to this")
    lateral_curvature_budget_per_m: float = setting(0.15, min=0.01, max=2.0,
                                                    doc="lateral moves are sized for path curvature under this")
    crawl_speed_mps: float = setting(1.0, min=0.0, max=10.0,
                                     doc="slower egos keep their heading in no-risk lane keeping (no steering back)")
    # Contrast sets: no-risk twins with the kinematics of the risky categories, so motion alone cannot decide.
    no_risk_twin_share: float = setting(0.9, min=0.0, max=1.0,
                                        doc="no-risk candidates drawn as a twin of a risky motion (the rest: "
                                            "comfortable lane keeping or a comfortable lane change)")
    # A tuple, not a mapping: the config keys the compiled kernel's cache, so it must hash.
    no_risk_twin_weights: tuple[float, float, float, float] = setting(
        (4.0, 1.0, 1.0, 1.0), min=0.0, max=1000.0,
        doc="relative share of each twin kind: legal lane change, firm braking, brisk acceleration, near miss")
    firm_braking_decel_mps2: tuple[float, float] = setting((1.8, 2.5), min=0.1, max=15.0, ordered=True,
                                                           doc="twin of hard braking: mean deceleration whose 1.5x "
                                                               "peak stays inside the threshold")
    brisk_accel_mps2: tuple[float, float] = setting((1.0, 1.5), min=0.1, max=15.0, ordered=True,
                                                    doc="twin of hard acceleration: mean acceleration whose 1.5x "
                                                        "peak stays inside the threshold")
    near_miss_clearance_m: tuple[float, float] = setting((0.4, 1.5), min=0.0, max=10.0, ordered=True,
                                                         doc="twin of a collision: pass a reachable road user this "
                                                             "far clear of its box")
    collision_in_lane_share: float = setting(0.85, min=0.0, max=1.0,
                                             doc="collision candidates aimed at road users in the ego's path "
                                                 "(rear-ending a lead, a crossing pedestrian or cyclist, a cut-in) "
                                                 "with a moderate speed change, instead of any reachable one")
    in_lane_m: float = setting(1.0, min=0.1, max=5.0, doc="'in the ego's path': within this of its lateral offset")
    moderate_accel_mps2: tuple[float, float] = setting((-3.0, 1.6), min=-15.0, max=15.0, ordered=True,
                                                       doc="in-lane collisions need a mean acceleration in this "
                                                           "range (their peak stays inside the comfort limits)")


@dataclasses.dataclass(frozen=True)
class SimulatorConfig:
    reference: ReferenceConfig = section(ReferenceConfig)
    map_index: MapIndexConfig = section(MapIndexConfig)
    categories: CategoryConfig = section(CategoryConfig)
    collision_top_k_agents: int = setting(4, min=1, max=1024,
                                          doc="agents per candidate checked exactly after the distance pre-filter")


def load_simulator_configs(sim_path: str | Path | None, rules_path: str | Path | None,
                           overrides: Sequence[str] = ()) -> tuple[SimulatorConfig, RulesConfig]:
    """Both configs; ``rules.KEY=VALUE`` overrides go to the rules, the rest to the simulator."""
    rule_overrides = [o.removeprefix("rules.") for o in overrides if o.startswith("rules.")]
    sim_overrides = [o for o in overrides if not o.startswith("rules.")]
    return (load_config(SimulatorConfig, sim_path, sim_overrides),
            load_config(RulesConfig, rules_path, rule_overrides))
