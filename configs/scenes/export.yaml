# drivemrp scenes export (nuPlan, AV2, CommonRoad): anchors, the map radius, filters; nuPlan's boundary-type mapping.
# Override a key with --set KEY=VALUE, e.g. --set locations=[las_vegas] --set anchor_every_s=0.5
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
anchor_every_s: 1.0  # one scene every this many seconds of a log; [0.1, 600.0]
scenario_types: []  # only anchors tagged with these types (empty = every anchor)
locations: []  # only logs of these log.location values (empty = all)
logs: []  # only these log names (empty = all)
require_camera: false  # skip scenes without a CAM_F0 image within 50 ms of t0
map_radius_m: 80.0  # map elements within this distance of the ego; [10.0, 1000.0]
step_tolerance_s: 0.025  # a sweep this close to a 0.1 s grid time fills that step; otherwise it is invalid; [0.001, 0.5]
camera_channel: CAM_F0  # the camera whose calibration and images the scenes carry
boundary_types: {'0': 1.0, '2': 2.0}  # boundaries.boundary_type_fid -> LineType value (1 dashed, 2 solid, 3 double solid, 0 virtual); undocumented by the devkit: 0 dashed, 2 solid, others virtual
commonroad_ego: longest  # CommonRoad: the recorded vehicle each scene is built around: the one observed longest, or every vehicle in turn (--ego)
commonroad_min_history_s: 1.0  # CommonRoad: an anchor needs at least this much history (the scenarios are often 4-6 s long); earlier steps are invalid; [0.0, 60.0]
stop_line_types: [stop_sign, traffic_light]  # stop_polygons whose stop_polygon_type_fid (devkit StopLineType) becomes a painted stop line; turn stops and crossing areas are not lines on the road
