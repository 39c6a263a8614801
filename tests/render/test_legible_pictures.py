"""The pictures as a model meets them: colours off the speed scale, road users' motion from t0 and before only,
the ego box on top, the path inside the fitted frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivemrp.render import palette
from drivemrp.render.bev import BevCanvas, draw_trajectory_bev, fit_frame, render_bev_base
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
