# Scoring given trajectories (drivemrp score, drivemrp.sim.scoring): how poses become kinematics.
# Rule thresholds are configs/rules.yaml; the map indexes are configs/sim.yaml's map_index and reference.
smoothing_window_s: 0.9  # Savitzky-Golay window of the kinematics; [0.2, 5.0]
smoothing_polyorder: 3  # [1, 5]
standstill_speed_mps: 0.2  # below this a heading read from the path is held; [0.0, 5.0]
curvature_min_speed_mps: 1.0  # path curvature is 0 below this speed; [0.0, 20.0]
use_history: true  # the scene's logged ego history joins the candidate for the derivatives
max_start_offset_m: 0.5  # a candidate starting farther from the ego's rear axle is refused; [0.0, 100.0]
exact_drivable_points: 32  # corner-steps per candidate with an exact drivable distance (0: raster only); [0, 120]
top_k_agents: 4  # agents per candidate checked exactly after the pre-filter; [1, 1024]
exact_where_saturated: false  # candidates with more road users within the pre-filter's bound than top_k_agents are scored again against every road user (their contact, its step, road user and class exact; in dense traffic most candidates are, and scoring is several times slower)
