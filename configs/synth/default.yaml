# drivemrp synth: scenes -> simulator -> render -> captions -> the dataset folder (DESIGN.md).
# Every key has its default here; override one with --set KEY=VALUE (e.g. --set dataset.num_samples=500).
# The sections bev, front_view, procedural, simulator and rules are the same as in the single-stage configs.
seed: 0  # scenes, candidates, wording and splits all follow it; [0, 2147483647]
workers: 0  # render processes (0 = one per CPU core); [0, 1024]
dataset:  # How many samples, which label mix, which splits.
  num_samples: 1000  # [1, 100000000]
  label_mix: {no_risk: 1.0, collision: 1.0, abnormal_acceleration: 1.0, abnormal_deceleration: 1.0, illegal_lane_change: 1.0}  # relative share of each label (normalised); >= 0
  split_ratios: [0.8, 0.1, 0.1]  # train, val, test shares of the scenes (by log); [0.0, 1.0]
  max_samples_per_scene_per_label: 2  # spreads each label over scenes; [1, 10000]
  work_units: 16  # independent parts of the run (the unit of resume and sharding); changing it changes the dataset; [1, 100000]
  max_scenes_per_unit: 100000  # a unit stops here even if short; [1, 100000000]
  scenes_per_batch: 16  # scenes per simulator call; [1, 4096]
  missing_camera_image: skip  # a scene whose camera image file is missing: skip it, or write samples without a front view
  png_compression: 1  # PNG zlib level (1 = fast, 9 = small); [0, 9]
  write_plain_images: false  # also bev_plain.png / front_view_plain.png without the trajectory (for training on numeric waypoints instead of the drawing)
bev:  # The top-down layout: ego-frame, heading up, the ego low in the picture so the horizon fits ahead.
  width_px: 448  # [64, 4096]
  height_px: 448  # [64, 4096]
  metres_per_pixel: 0.25  # [0.02, 5.0]
  ego_row_fraction: 0.75  # ego rear axle row, from the top; [0.0, 1.0]
  max_speed_mps: 30.0  # top of the speed colour scale; [1.0, 100.0]
  draw_history: true  # the ego's past 2 s as a faded line
  draw_agent_ids: true
  draw_legend: true
  trajectory_thickness_px: 3  # [1, 32]
  dash_m: [3.0, 6.0]  # dashed lines: paint, gap; [0.1, 100.0]
front_view:  # The front camera view: the scene image (or a synthetic one) with the trajectory projected in.
  width_px: 640  # output width; the camera is rescaled to it; [64, 8192]
  near_plane_m: 0.5  # geometry closer to the camera is clipped; [0.01, 10.0]
  far_m: 150.0  # the synthetic view draws the ground this far; [10.0, 2000.0]
  ribbon: true  # the trajectory as a ribbon of the ego's width; else a thick line
  ribbon_alpha: 0.75  # [0.0, 1.0]
  max_speed_mps: 30.0  # [1.0, 100.0]
  draw_legend: true
caption_llm:  # Optional rewrite of the template captions through an OpenAI-compatible chat endpoint.
  url: ''  # base URL, e.g. http://127.0.0.1:8000/v1 ('' = templates only)
  model: ''  # model name sent to the endpoint
  api_key_env: DRIVEMRP_CAPTION_API_KEY  # environment variable holding the key, if any
  timeout_s: 30.0  # [0.1, 600.0]
  retries: 2  # [0, 10]
  temperature: 0.7  # [0.0, 2.0]
procedural:  # The whole generator config.
  limits:  # Padding sizes and the time grid shared by every scene of a run.
    num_history_steps: 20  # steps before t0 (2 s at 0.1 s); [1, 200]
    num_future_steps: 30  # steps after t0 (3 s at 0.1 s); [1, 300]
    dt_s: 0.1  # time step, s; [0.01, 1.0]
    max_agents: 64  # [1, 1024]
    max_lanes: 32  # [1, 1024]
    lane_points: 48  # points per lane centreline; [2, 1024]
    max_line_segments: 512  # [1, 16384]
    max_drivable_polygons: 8  # [1, 1024]
    polygon_vertices: 160  # [3, 4096]
    max_crosswalks: 8  # [1, 256]
    crosswalk_vertices: 8  # [3, 64]
  layout:  # Road layouts and their geometry.
    weights: {curve: 0.25, intersection: 0.3, merge: 0.2, straight: 0.25}  # relative frequency of each layout; >= 0
    lanes_ego_direction: [2, 5]  # lanes in the ego's direction; [1, 6]
    lanes_oncoming: [1, 3]  # lanes the other way on two-way roads; [1, 4]
    two_way_probability: 0.6  # straight/curved roads with oncoming lanes (else one-way, median edge); [0.0, 1.0]
    lane_width_m: [3.0, 3.8]  # [2.5, 5.0]
    curve_radius_m: [80.0, 600.0]  # [30.0, 5000.0]
    road_behind_m: 50.0  # map extent behind the ego; [10.0, 500.0]
    road_ahead_m: 110.0  # map extent ahead of the ego; [30.0, 500.0]
    solid_lane_line_probability: 0.15  # chance that a line between same-direction lanes is solid; [0.0, 1.0]
    intersection_distance_m: [18.0, 60.0]  # ego to the intersection centre; [5.0, 200.0]
    crosswalk_width_m: [3.0, 4.5]  # [1.0, 10.0]
    merge_distance_m: [-10.0, 50.0]  # ego to the start of the acceleration lane; [-100.0, 200.0]
    acceleration_lane_m: [60.0, 120.0]  # [20.0, 400.0]
    speed_limit_mps: [8.3, 33.3]  # [1.0, 40.0]
    segment_length_m: 5.0  # line sampling step on curves; [0.5, 50.0]
  traffic:  # Agents and their behaviour.
    vehicles_per_100m_per_lane: [0.8, 4.0]  # [0.0, 20.0]
    time_headway_s: [1.0, 2.5]  # [0.3, 10.0]
    min_gap_m: 2.5  # bumper-to-bumper gap at standstill; [0.5, 20.0]
    desired_speed_factor: [0.7, 1.1]  # lane speed as a fraction of the limit; [0.0, 2.0]
    lane_change_probability: 0.08  # per vehicle; [0.0, 1.0]
    lane_change_duration_s: [3.0, 5.0]  # [1.0, 10.0]
    lead_vehicle_probability: 0.7  # chance of a lead vehicle in the ego lane within 60 m; [0.0, 1.0]
    truck_probability: 0.1  # [0.0, 1.0]
    pedestrians: [0, 4]  # [0, 32]
    jaywalker_probability: 0.1  # [0.0, 1.0]
    cyclist_probability: 0.3  # [0.0, 1.0]
    parked_vehicles: [0, 3]  # [0, 32]
    static_object_probability: 0.15  # cones/barriers on the shoulder; [0.0, 1.0]
    idm_max_accel_mps2: 1.5  # [0.1, 5.0]
    idm_comfort_decel_mps2: 2.5  # [0.1, 8.0]
  ego:  # The ego vehicle (defaults: nuPlan's Chrysler Pacifica).
    length_m: 5.176  # [1.0, 20.0]
    width_m: 2.297  # [0.5, 4.0]
    rear_axle_to_center_m: 1.461  # [0.0, 10.0]
    speed_mps: [0.0, 30.0]  # [0.0, 60.0]
    stopped_probability: 0.08  # [0.0, 1.0]
    accel_mps2: [-2.0, 1.5]  # [-8.0, 8.0]
    lateral_offset_m: 0.3  # max offset from the lane centre; [0.0, 2.0]
    heading_noise_rad: 0.02  # [0.0, 0.5]
  camera:  # The front camera, about nuPlan's CAM_F0.
    image_width_px: 1920  # [16, 8192]
    image_height_px: 1080  # [16, 8192]
    horizontal_fov_deg: [60.0, 70.0]  # [10.0, 170.0]
    mount_x_m: [1.6, 1.8]  # ahead of the rear axle; [-5.0, 10.0]
    mount_height_m: [1.45, 1.6]  # [0.3, 5.0]
    pitch_down_deg: [0.5, 3.0]  # [-20.0, 20.0]
  scenes_per_file: 250  # scenes per scene file (shard); [1, 100000]
simulator:
  reference:  # The ego lane as the Frenet reference line.
    step_m: 0.5  # uniform sample spacing; [0.05, 5.0]
    num_points: 400  # samples (step_m x num_points = its length); [16, 10000]
    behind_m: 20.0  # reference start behind the ego; [0.0, 200.0]
    min_ahead_m: 30.0  # a shorter lane ahead of the ego skips the scene; [1.0, 500.0]
    max_lateral_offset_m: 3.0  # ego to its lane centre, at most; [0.1, 20.0]
    max_heading_offset_rad: 0.8  # ego heading vs its lane, at most; [0.05, 3.2]
  map_index:  # Per-scene map indexes: the drivable-area distance raster and the line-segment bins.
    drivable_resolution_m: 0.2  # raster cell size; [0.02, 2.0]
    drivable_x_range_m: [-20.0, 150.0]  # raster extent, ego frame
    drivable_y_range_m: [-60.0, 60.0]  # raster extent, ego frame
    line_bin_m: 4.0  # arc-length bin of the line-segment index; [0.5, 50.0]
    segments_per_bin: 8  # illegal segments kept per bin (nearest first); [1, 256]
    line_lateral_reach_m: 20.0  # lines farther from the reference are ignored; [1.0, 200.0]
  categories:  # How candidates of each risk category are drawn (the intent; labels come from the rules).
    candidates_per_category: 16  # per scene and category; [1, 100000]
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
  collision_top_k_agents: 4  # agents per candidate checked exactly after the distance pre-filter; [1, 1024]
rules:
  collision_margin_m: 0.3  # ego footprint within this distance of an agent box = collision; [0.0, 5.0]
  max_longitudinal_accel_mps2: 2.4  # nuPlan ego_lon_acceleration max; [0.1, 10.0]
  min_longitudinal_accel_mps2: -4.05  # nuPlan ego_lon_acceleration min; [-20.0, -0.1]
  accel_min_duration_s: 0.5  # sustained at least this long; [0.0, 3.0]
  drivable_tolerance_m: 0.3  # allowed departure from the drivable area; [0.0, 3.0]
  illegal_line_types: [solid, double_solid, road_edge]  # line types whose crossing is illegal
  feasible_max_accel_mps2: 8.0  # [0.1, 30.0]
  feasible_max_jerk_mps3: 25.0  # [0.1, 200.0]
  feasible_max_curvature_per_m: 0.3  # [0.01, 5.0]
  allow_reversing: false
