# Risk synthesis (drivemrp simulate): the reference line, the map indexes, how candidates of each
# category are drawn. Rule thresholds are in configs/rules.yaml (override them with --set rules.KEY=VALUE).
reference:  # The ego lane as the Frenet reference line.
  step_m: 0.5  # uniform sample spacing; [0.05, 5.0]
  num_points: 400  # samples (step_m x num_points = its length); [16, 10000]
  behind_m: 20.0  # reference start behind the ego; [0.0, 200.0]
  min_ahead_m: 30.0  # a shorter lane ahead of the ego skips the scene; [1.0, 500.0]
  max_lateral_offset_m: 3.0  # ego to its lane centre, at most; [0.1, 20.0]
  max_heading_offset_rad: 0.8  # ego heading vs its lane, at most; [0.05, 3.2]
  join_distance_m: 1.0  # a lane starting this close to the end of the ego's continues it; [0.0, 10.0]
  max_join_turn_rad: 0.8  # and turning at most this much where they meet; [0.0, 3.2]
  smoothing_tolerance_m: 0.05  # smoothing spline residual per centreline point (0 = off); [0.0, 1.0]
map_index:  # Per-scene map indexes: the drivable-area distance raster and the line-segment bins.
  drivable_resolution_m: 0.2  # raster cell size; [0.02, 2.0]
  drivable_x_range_m: [-20.0, 150.0]  # raster extent, ego frame
  drivable_y_range_m: [-60.0, 60.0]  # raster extent, ego frame
  line_bin_m: 4.0  # arc-length bin of the line-segment index; [0.5, 50.0]
  segments_per_bin: 8  # illegal segments kept per bin (nearest first); [1, 256]
  line_lateral_reach_m: 20.0  # lines farther from the reference are ignored; [1.0, 200.0]
categories:  # How candidates of each risk category are drawn (the intent; labels come from the rules).
  candidates_per_category: 64  # per scene and category; [1, 100000]
  collision_time_s: [1.0, 3.0]  # hazard time t* in the horizon; [0.1, 20.0]
  collision_max_lateral_m: 8.0  # agents farther across are not targets; [0.5, 50.0]
  braking_decel_mps2: [4.2, 5.2]  # mean deceleration; the jerk-limited profile peaks at 1.5x; [0.1, 15.0]
  braking_duration_s: [0.8, 3.0]  # [0.1, 20.0]
  min_braking_speed_mps: 3.0  # slower egos cannot brake hard; [0.0, 50.0]
  speedup_accel_mps2: [2.6, 4.2]  # mean acceleration; the profile peaks at 1.5x; [0.1, 15.0]
  speedup_duration_s: [1.0, 3.0]  # [0.1, 20.0]
  max_speed_mps: 40.0  # [1.0, 100.0]
  comfort_accel_mps2: [-1.2, 0.9]  # mean acceleration of no-risk speed profiles; [-10.0, 10.0]
  legal_lane_change_probability: 0.25  # no-risk candidates that change lanes over a dashed line; [0.0, 1.0]
  lane_change_duration_s: [1.8, 3.0]  # [0.5, 20.0]
  beyond_line_m: [0.8, 2.2]  # illegal lane changes end this far past the line; [0.0, 20.0]
  lane_keep_duration_s: [2.0, 3.0]  # [0.5, 20.0]
  min_lateral_move_speed_mps: 3.0  # lane changes from slower speeds first speed up to this; [0.0, 50.0]
  logged_stop_speed_mps: 0.3  # a logged future that stays below this speed stands still; [0.0, 5.0]
  lateral_curvature_budget_per_m: 0.15  # lateral moves are sized for path curvature under this; [0.01, 2.0]
  crawl_speed_mps: 1.0  # slower egos keep their heading in no-risk lane keeping (no steering back); [0.0, 10.0]
collision_top_k_agents: 4  # agents per candidate checked exactly after the distance pre-filter; [1, 1024]
