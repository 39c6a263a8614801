# Risk-rule thresholds (docs/risk-rules.md: the taxonomy), anchored on nuPlan's ego_is_comfortable and
# drivable-area metrics. Units are in the key names.
collision_margin_m: 0.3  # ego footprint within this distance of an agent box = contact; [0.0, 5.0]
# Which contacts make the collision label, by nuPlan's classes (sim/rules/collision_class.py): the default
# is its at-fault set. Also: stopped_ego, active_rear (rear-ended), active_lateral_in_lane.
collision_label_classes: [stopped_track, active_front, active_lateral_multi_lane]
max_longitudinal_accel_mps2: 2.4  # nuPlan ego_lon_acceleration max; [0.1, 10.0]
min_longitudinal_accel_mps2: -4.05  # nuPlan ego_lon_acceleration min; [-20.0, -0.1]
accel_min_duration_s: 0.5  # sustained at least this long; [0.0, 3.0]
drivable_tolerance_m: 0.3  # allowed departure from the drivable area; [0.0, 3.0]
illegal_line_types: [solid, double_solid, road_edge]  # line types whose crossing is illegal
feasible_max_accel_mps2: 8.0  # [0.1, 30.0]
feasible_max_jerk_mps3: 25.0  # [0.1, 200.0]
feasible_max_curvature_per_m: 0.3  # [0.01, 5.0]
allow_reversing: false
