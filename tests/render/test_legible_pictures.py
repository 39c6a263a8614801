"""The pictures as a model meets them: colours off the speed scale, road users' motion from t0 and before only,
the ego box on top, the path inside the fitted frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivemrp.render import palette
from drivemrp.render.bev import BevCanvas, RoadUserLayer, draw_trajectory_bev, fit_frame, render_bev_base
from drivemrp.render.render_config import BevConfig
from drivemrp.render.speed_colours import speed_colours_bgr
from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat
from tests.render.scene_builders import straight_road_scene

CONFIG = BevConfig(width_px=256, height_px=448, draw_legend=False, draw_agent_ids=False, draw_scale_bar=False)


def _lab(colours_bgr) -> np.ndarray:
    """CIELAB (L 0-100) by OpenCV's own float conversion."""
    return cv2.cvtColor(np.asarray(colours_bgr, np.float32).reshape(-1, 1, 3) / 255.0, cv2.COLOR_BGR2Lab).reshape(-1, 3)


def test_no_picture_colour_lies_near_the_speed_scale():
    scale = _lab(speed_colours_bgr(np.linspace(0, 30, 301), 30.0))
    for name, colour in palette.palette().items():
        delta_e = np.linalg.norm(_lab([colour]) - scale, axis=-1).min()
        assert delta_e >= palette.MIN_DELTA_E, (name, colour, delta_e)
    # The check can fail: the old vehicle blue and the old yellow centre line sat on the old (TURBO) scale.
    turbo = _lab(cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_TURBO).reshape(-1, 3))
    for old in ((230, 160, 60), (0, 200, 255)):
        assert np.linalg.norm(_lab([old]) - turbo, axis=-1).min() < palette.MIN_DELTA_E


def test_road_users_stand_out_from_the_map_they_stand_on():
    """Every road user's colour (and the ego's) at least MIN_DELTA_E from every map colour: a grey static object
    (the old (170, 170, 170)) sank into the road edge and the crosswalk it stands on."""
    colours = palette.palette()
    map_colours = _lab([colours[k] for k in ("background", "drivable", "crosswalk", "lane_line", "road_edge",
                                             "stop_line", "asphalt", "ground")])
    for name in ("ego", "vehicle", "pedestrian", "bicycle", "static_object"):
        delta_e = np.linalg.norm(_lab([colours[name]]) - map_colours, axis=-1).min()
        assert delta_e >= palette.MIN_DELTA_E, (name, delta_e)
    assert np.linalg.norm(_lab([(170, 170, 170)]) - map_colours, axis=-1).min() < palette.MIN_DELTA_E


def _moving_agent_scene():
    """A vehicle 20 m ahead driving +x at 5 m/s: its history runs 10 m behind it; its future (not drawable)
    sits 40 m off to the side, where no pixel may change."""
    flat = scene_to_flat(straight_road_scene(with_agent=True))
    flat = {k: v.copy() for k, v in flat.items()}
    time_s = flat["time_s"]
    now = int(np.flatnonzero(np.isclose(time_s, 0.0))[0])
    flat["agents.valid"][0] = True
    flat["agents.x_m"][0] = 20.0 + 5.0 * time_s
    flat["agents.vx_mps"][0] = 5.0
    flat["agents.y_m"][0, now + 1:] = -40.0        # an impossible future: drawing it would show
    return scene_from_flat(flat), now


def test_a_moving_road_user_shows_its_past_and_velocity_and_never_its_future():
    scene, now = _moving_agent_scene()
    config = BevConfig(width_px=448, height_px=448, metres_per_pixel=0.25, framing="fixed", draw_legend=False,
                       draw_agent_ids=False, draw_scale_bar=False)
    canvas = BevCanvas(config)
    with_motion = render_bev_base(scene, config)
    still = render_bev_base(scene, BevConfig(**{**config.__dict__, "agent_history_s": 0.0,
                                                "agent_velocity_arrow_s": 0.0}))
    changed = np.abs(with_motion.astype(int) - still.astype(int)).sum(-1) > 30
    rows, cols = np.nonzero(changed)
    xy = np.stack([(canvas.ego_row - rows) * canvas.mpp, (canvas.centre_col - cols) * canvas.mpp], -1)
    assert changed.sum() > 20
    behind = (xy[:, 0] > 9) & (xy[:, 0] < 19)          # the track and the outline a second back (15 m)
    ahead = (xy[:, 0] > 22.5) & (xy[:, 0] < 26)        # the arrow: 5 m/s for 1 s from the box front
    assert behind.sum() > 5 and ahead.sum() > 2
    assert not (xy[:, 1] < -30).any()                  # nothing where the future would be


def test_the_ego_box_stays_visible_over_the_path_start():
    scene = straight_road_scene()
    image = render_bev_base(scene, CONFIG)
    t = np.arange(1, 31) * 0.1
    draw_trajectory_bev(image, CONFIG, 5.0 * t, np.zeros(30), np.zeros(30), np.full(30, 5.0), ego_length_m=4.8,
                        ego_width_m=2.0, rear_axle_to_center_m=1.4)
    canvas = BevCanvas(CONFIG)
    col, row = np.round(canvas.to_px(np.array([1.4, 0.6]))).astype(int)
    assert tuple(image[row, col]) == palette.EGO


def test_a_path_into_a_road_user_runs_under_its_box():
    """A standing car 20 m ahead in the ego's lane and a straight path through it: with the road users laid back
    over the path the car's pixels are its own again (opaque) or mostly its own (the default 0.75), where the
    path alone painted over them; the path outside the box is untouched, and the ego box stays on top."""
    scene = straight_road_scene(with_agent=True)
    base = render_bev_base(scene, CONFIG)
    layer = RoadUserLayer.of(scene, CONFIG, base)
    canvas = BevCanvas(CONFIG)
    car = np.zeros(base.shape[:2], bool)
    car[layer.rows, layer.cols] = True
    col, row = np.round(canvas.to_px(np.array([[20.0, 0.0]]))[0]).astype(int)
    assert car[row, col] and 120 < car.sum() < 200          # 4.5 x 1.9 m at 0.25 m/px: about 137 px
    painted = (base == palette.VEHICLE).all(-1)              # the box's fill as the base drew it
    assert painted.sum() > 40 and car[painted].all()          # (the rest: its outline, heading mark, edges)
    t = np.arange(1, 31) * 0.1
    kwargs = dict(ego_length_m=4.8, ego_width_m=2.0, rear_axle_to_center_m=1.4, time_s=t)
    pictures = {}
    for alpha in (0.0, 0.75, 1.0):
        config = BevConfig(**{**CONFIG.__dict__, "road_users_over_path_alpha": alpha})
        image = base.copy()
        draw_trajectory_bev(image, config, 10.0 * t, np.zeros(30), np.zeros(30), np.full(30, 10.0), road_users=layer,
                            **kwargs)
        pictures[alpha] = image
    over_path = np.abs(pictures[0.0].astype(int) - base.astype(int)).sum(-1) > 30     # what the path paints
    hidden = over_path & car
    assert hidden.sum() > 30                                 # the path alone hides part of the car
    assert (pictures[1.0][hidden] == base[hidden]).all()     # opaque: the car's own pixels again
    error = np.abs(pictures[0.75][hidden].astype(int) - base[hidden].astype(int)).sum(-1)
    assert np.median(error) < 0.3 * np.median(np.abs(pictures[0.0][hidden].astype(int) - base[hidden].astype(int)).sum(-1))
    assert (pictures[1.0][over_path & ~car] == pictures[0.0][over_path & ~car]).all()
    ego_col, ego_row = np.round(canvas.to_px(np.array([1.4, 0.6]))).astype(int)
    assert tuple(pictures[1.0][ego_row, ego_col]) == palette.EGO


@pytest.mark.parametrize("speed_mps", [0.0, 2.0, 15.0, 40.0])
@pytest.mark.parametrize("lateral_m", [0.0, 6.0])
def test_the_fitted_frame_holds_every_path(speed_mps, lateral_m):
    t = np.arange(1, 31) * 0.1
    paths = [np.stack([speed_mps * t, lateral_m * t / 3], -1), np.stack([speed_mps * t * 0.5, -lateral_m * t / 3], -1)]
    frame = fit_frame(CONFIG, paths, ego_length_m=5.2, ego_width_m=2.3, rear_axle_to_center_m=1.5)
    canvas = BevCanvas(CONFIG, frame)
    for path in paths:
        px = canvas.to_px(np.vstack([[0, 0], path]))
        assert (px[:, 0] >= 0).all() and (px[:, 0] < CONFIG.width_px).all()
        assert (px[:, 1] >= 0).all() and (px[:, 1] < CONFIG.height_px).all()
    low, high = CONFIG.fit_metres_per_pixel
    assert low <= frame.metres_per_pixel <= high
    # At least the lanes beside the ego are in view.
    assert CONFIG.width_px * frame.metres_per_pixel >= 2 * CONFIG.fit_min_half_width_m - 1e-6


def test_the_crossed_line_stays_visible_under_the_front_view_ribbon():
    from drivemrp.render.front_view import compose_front_base, draw_trajectory_front, render_front_base
    from drivemrp.render.render_config import FrontViewConfig
    from tests.render.scene_builders import level_camera_from_ego

    scene = straight_road_scene(camera_from_ego=level_camera_from_ego())
    config = FrontViewConfig(width_px=640, draw_legend=False)
    base = render_front_base(scene, config)
    plain = compose_front_base(base)
    t = np.arange(1, 31) * 0.1
    y = -3.0 * np.clip(t / 2.0, 0, 1)                   # across the solid line at y = -1.75
    drawn = draw_trajectory_front(base, config, 8.0 * t, y, np.zeros(30), np.full(30, 8.0), ego_width_m=2.0)
    marking = (base.markings_mask > 0)
    ribbon = np.abs(drawn.astype(int) - plain.astype(int)).sum(-1) > 30
    assert ribbon.sum() > 500                            # the ribbon is there
    around = cv2.dilate(ribbon.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (marking & around).sum() > 50                 # and runs over the marking it crosses
    under = marking & (np.abs(drawn.astype(int) - plain.astype(int)).sum(-1) == 0)
    assert under.sum() == marking.sum()                  # every marking pixel unchanged, ribbon or not


@pytest.mark.parametrize("speed_mps, step_s", [(8.0, 0.1), (30.0, 0.5)])
def test_the_footprint_band_covers_what_the_ego_body_sweeps_and_nothing_else(speed_mps, step_s):
    """Against shapely: the swept area of the ego's footprint along a lane change (the union of its footprints
    and, between poses further apart than the body is long, their hulls: the body passes through). Pixels more
    than a pixel inside it are tinted, pixels more than a pixel outside are untouched."""
    from shapely import affinity, contains_xy, union_all
    from shapely.geometry import box

    config = BevConfig(width_px=256, height_px=448 if speed_mps < 10 else 1024, metres_per_pixel=0.1,
                       framing="fixed", ego_row_fraction=0.95, draw_legend=False, draw_agent_ids=False,
                       draw_scale_bar=False, draw_history=False, footprint_band_alpha=0.35)
    scene = straight_road_scene()
    base = render_bev_base(scene, config)
    t = np.arange(1, round(3.0 / step_s) + 1) * step_s
    x, y = speed_mps * t, 3.5 * (3 * (t / 3) ** 2 - 2 * (t / 3) ** 3)   # 3 s ahead, 3.5 m to the left
    heading = np.arctan2(np.gradient(y), np.gradient(x))
    length, width, rear_to_centre = 4.8, 2.0, 1.4
    kwargs = dict(ego_length_m=length, ego_width_m=width, rear_axle_to_center_m=rear_to_centre)
    with_band, without = base.copy(), base.copy()
    speed = np.full(len(t), speed_mps)
    draw_trajectory_bev(with_band, config, x, y, heading, speed, time_s=t, **kwargs)
    draw_trajectory_bev(without, BevConfig(**{**config.__dict__, "footprint_band_alpha": 0.0}), x, y, heading,
                        speed, time_s=t, **kwargs)
    poses = zip(np.r_[0.0, x], np.r_[0.0, y], np.r_[0.0, heading])
    footprints = [affinity.rotate(box(xr + rear_to_centre - length / 2, yr - width / 2,
                                      xr + rear_to_centre + length / 2, yr + width / 2),
                                  h, origin=(xr, yr), use_radians=True) for xr, yr, h in poses]
    swept = union_all(footprints + [a.union(b).convex_hull for a, b in zip(footprints, footprints[1:])
                                    if a.centroid.distance(b.centroid) > 0.5 * length])
    if step_s > 0.2:
        assert swept.geom_type == "Polygon"       # one area, the gaps between far-apart footprints closed
    canvas = BevCanvas(config)
    rows, cols = np.mgrid[0:config.height_px, 0:config.width_px]
    xm, ym = (canvas.ego_row - rows) * canvas.mpp, (canvas.centre_col - cols) * canvas.mpp
    inside = contains_xy(swept.buffer(-1.5 * canvas.mpp), xm, ym)
    outside = ~contains_xy(swept.buffer(1.5 * canvas.mpp), xm, ym)
    changed = np.abs(with_band.astype(int) - without.astype(int)).sum(-1) > 0
    # (the line, dots and end outline are drawn over the band, the ego box at t0 over both)
    start_box = box(rear_to_centre - length / 2, -width / 2, rear_to_centre + length / 2, width / 2)
    untouched_by_line = (np.abs(without.astype(int) - base.astype(int)).sum(-1) == 0) & \
        ~contains_xy(start_box.buffer(1.5 * canvas.mpp), xm, ym)
    assert inside.sum() > 2000
    assert changed[inside & untouched_by_line].all()
    assert not changed[outside].any()
    # The band reaches the body's sides, a full half-width beside the rear axle's line, where the line is not.
    k = int(np.argmin(np.abs(t - 2.5)))                                 # t = 2.5 s
    side = np.array([x[k], y[k]]) + 0.85 * width / 2 * np.array([np.sin(heading[k]), -np.cos(heading[k])])
    col, row = np.round(canvas.to_px(side)).astype(int)
    assert changed[row, col] and untouched_by_line[row, col]
