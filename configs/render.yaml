# Rendering (the render stage): the BEV layout and the front view with the trajectory drawn in.
# drivemrp synth composes both sections (configs/synth/default.yaml); override with --set bev.KEY=VALUE.
bev:  # The top-down layout: ego frame, heading up, fitted to each scene (or a fixed scale and ego place).
  width_px: 256  # portrait: paths run up the picture, so a narrow frame spends its pixels on the road, not beside it; [64, 4096]
  height_px: 448  # [64, 4096]
  metres_per_pixel: 0.25  # [0.02, 5.0]
  ego_row_fraction: 0.75  # ego rear axle row, from the top; [0.0, 1.0]
  max_speed_mps: 30.0  # top of the speed colour scale; [1.0, 100.0]
  speed_scale: sqrt  # colour at sqrt(speed / max_speed_mps) (sqrt: half the colours for the slowest quarter, so a crawl and a stop differ) or at speed / max_speed_mps (linear)
  draw_history: true  # the ego's past 2 s as a faded line
  draw_agent_ids: true
  draw_legend: true
  trajectory_thickness_px: 3  # path width; 3 px at 448 px stays >= 1 px at the 224-448 px a VLM's processor resizes to; [1, 32]
  dash_m: [3.0, 6.0]  # dashed lines: paint, gap; [0.1, 100.0]
  framing: fit  # fit: per scene, the scale and the ego's place are chosen so that every drawn path, the ego and the lanes beside it fill the frame (never leaving it); fixed: metres_per_pixel and ego_row_fraction as given
  fit_margin_m: 6.0  # fit: room around the paths ahead, behind and aside; [0.0, 100.0]
  fit_min_half_width_m: 9.0  # fit: at least this much to each side of the ego (the lanes beside it); [1.0, 200.0]
  fit_min_length_m: 30.0  # fit: at least this much along the heading; [5.0, 1000.0]
  fit_metres_per_pixel: [0.06, 0.6]  # fit: the scale stays in this range; [0.01, 5.0]
  agent_history_s: 2.0  # road users' past over this long: their centre's track and their outline a second back (t0 and before only: nobody knows their future); [0.0, 10.0]
  agent_velocity_arrow_s: 1.0  # road users' velocity as an arrow this many seconds long; [0.0, 5.0]
  draw_scale_bar: true  # a metre scale bar (the scale changes with the framing)
  road_users_over_path_alpha: 0.75  # road users' boxes drawn again over the path at this opacity: a path that runs into a car goes under it instead of hiding it (0: the path over everything); [0.0, 1.0]
  footprint_band_alpha: 0.0  # the area the ego's body sweeps along the path, tinted in the path's speed colours with its edge outlined, at this alpha (0: off; 0.35 reads well): a collision is the body, not the rear axle's line, meeting a road user (off by default: neither the pixel probe nor the tiny VLM read collisions better with it); [0.0, 1.0]
  closest_approach_within_m: 3.0  # for each road user the plan passes within this distance if it keeps its t0 velocity, the ego's and its outline at the moment of closest approach, joined to where it is now (0: off): contact with a moving road user is then two outlines touching, not timing to be read off the path against an arrow; [0.0, 50.0]
  closest_approach_fill_alpha: 0.45  # the closest-approach outlines also filled at this alpha (0: outlines only): translucent, so where the two bodies overlap both colours show; [0.0, 1.0]
  closest_approach_max_road_users: 2  # closest-approach marks for at most this many road users, nearest first; [1, 64]
  closest_approach_contact_ring_px: 14  # where the marks' two bodies touch (a contact if the road user keeps its t0 velocity), a white ring of this radius (px; a third as thick) around the place they meet (0: off): at the size a model sees the picture, touching and a metre apart look alike; [0, 256]
front_view:  # The front camera view: the scene image (or a synthetic one) with the trajectory projected in.
  width_px: 640  # output width; the camera is rescaled to it; [64, 8192]
  near_plane_m: 0.5  # geometry closer to the camera is clipped; [0.01, 10.0]
  far_m: 150.0  # the synthetic view draws the ground this far; [10.0, 2000.0]
  ribbon: true  # the trajectory as a ribbon of the ego's width; else a thick line
  ribbon_alpha: 0.6  # over a camera image the marking under the ribbon shows through; synthetic views draw markings over it; [0.0, 1.0]
  max_speed_mps: 30.0  # [1.0, 100.0]
  speed_scale: sqrt  # as the BEV's
  draw_legend: true
  virtual_camera: true  # scenes recorded without a camera (CommonRoad, Argoverse 2 forecasting) get the synthetic view from a standard front camera (the middle of the procedural camera's ranges), as procedural scenes do; false: their samples have the BEV only
