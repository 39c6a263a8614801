# Rendering (the render stage): the BEV layout and the front view with the trajectory drawn in.
# drivemrp synth composes both sections (configs/synth/default.yaml); override with --set bev.KEY=VALUE.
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
