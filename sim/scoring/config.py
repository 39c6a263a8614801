"""Settings of scoring given trajectories (``configs/score.yaml``): how poses become kinematics."""

from __future__ import annotations

import dataclasses

from drivemrp.config import setting


@dataclasses.dataclass(frozen=True)
class ScoringConfig:
    smoothing_window_s: float = setting(
        0.9, min=0.2, max=5.0,
        doc="Savitzky-Golay window of the kinematics (nuPlan smooths its comfort signals over 0.8 s at 0.1 s); "
            "shrunk to the samples there are")
    smoothing_polyorder: int = setting(3, min=1, max=5, doc="Savitzky-Golay polynomial order")
    standstill_speed_mps: float = setting(
        0.2, min=0.0, max=5.0,
        doc="below this speed a heading read from the path is held (a standing car's centimetre jitter "
            "would spin it)")
    curvature_min_speed_mps: float = setting(
        1.0, min=0.0, max=20.0, doc="path curvature is 0 below this speed (noise over speed cubed)")
    use_history: bool = setting(True, doc="the scene's logged ego history before t0 joins the candidate's "
                                          "samples for the derivatives (the ego's past is a fact at t0); a scene "
                                          "whose history has gaps joins with its t0 pose only")
    max_start_offset_m: float = setting(
        0.5, min=0.0, max=100.0,
        doc="a candidate's pose at t0 farther than this from the ego's rear axle is refused (wrong frame?)")
    exact_drivable_points: int = setting(
        32, min=0, max=120,
        doc="corner-steps per candidate whose drivable distance is made exact against the area's boundary edges: "
            "every corner of the raster's farthest points/4 steps (0: the raster alone, error under a cell; 32 is "
            "exact to 1 mm on the tests' paths except departures of a few cm the raster does not see)")
    top_k_agents: int = setting(4, min=1, max=1024,
                                doc="agents per candidate checked exactly after the distance pre-filter")
    exact_where_saturated: bool = setting(
        False, doc="candidates with more road users within the pre-filter's bound than top_k_agents are scored "
                   "again against every road user (their contact, its step, road user and class exact; in dense "
                   "traffic most candidates are, and scoring is several times slower)")
