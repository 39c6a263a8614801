import cv2
import numpy as np
import pytest

from drivemrp.render import palette
from drivemrp.render.bev import BevCanvas, dash_pieces, draw_trajectory_bev, line_arc_starts, render_bev_base
from drivemrp.render.render_config import BevConfig, FrontViewConfig
from drivemrp.render.speed_colours import (draw_speed_legend, legend_tick_rows, legend_ticks_mps, speed_colours_bgr,
                                           speed_fraction)
from tests.render.scene_builders import straight_road_scene

CONFIG = BevConfig(width_px=256, height_px=256, metres_per_pixel=0.25, draw_legend=False, draw_agent_ids=False,
                   draw_history=False)


def _column_profile(image, canvas, y_m, xs_m):
    pixels = np.round(canvas.to_px(np.stack([xs_m, np.full_like(xs_m, y_m)], -1))).astype(int)
    return image[pixels[:, 1], pixels[:, 0]].astype(int).sum(-1)


def test_dashed_line_pixels_alternate_and_solid_line_pixels_do_not():
    scene = straight_road_scene()
    image = render_bev_base(scene, CONFIG)
    canvas = BevCanvas(CONFIG)
    xs = np.arange(2.0, 40.0, 0.25)
    dashed = _column_profile(image, canvas, 1.75, xs) > 400
    solid = _column_profile(image, canvas, -1.75, xs) > 400
    assert solid.all()
    # 3 m paint, 6 m gap: about a third painted, and several separate dashes along 38 m.
    assert 0.2 < dashed.mean() < 0.5
    assert np.count_nonzero(np.diff(dashed.astype(int)) == 1) >= 3


def test_dash_pieces_follow_the_arc_length_across_segments():
    starts = np.array([[0.0, 0.0], [4.0, 0.0]])
    ends = np.array([[4.0, 0.0], [20.0, 0.0]])
    a, b = dash_pieces(starts, ends, line_arc_starts(starts, ends, np.array([0, 0])), 3.0, 6.0)
    painted = np.sort(np.stack([a[:, 0], b[:, 0]], -1), 0)
    # Dashes at [0, 3], [9, 12], [18, 20]: the pattern does not restart at the second segment.
    assert np.allclose(painted, [[0, 3], [9, 12], [18, 20]])


def test_trajectory_colour_follows_speed_and_drawing_is_deterministic():
    scene = straight_road_scene()
    t = np.arange(1, 31) * 0.1
    speed = 2.0 + 8.0 * t                                  # 2.8 -> 26 m/s
    x = 2.0 * t + 4.0 * t ** 2
    kwargs = dict(ego_length_m=4.8, ego_width_m=2.0, rear_axle_to_center_m=1.4)
    image = render_bev_base(scene, CONFIG)
    first = image.copy()
    draw_trajectory_bev(first, CONFIG, x, np.zeros(30), np.zeros(30), speed, **kwargs)
    second = image.copy()
    draw_trajectory_bev(second, CONFIG, x, np.zeros(30), np.zeros(30), speed, **kwargs)
    assert np.array_equal(first, second)
    canvas = BevCanvas(CONFIG)
    # (poses in front of the ego box, which is drawn again over the path's start)
    early = first[tuple(np.round(canvas.to_px(np.array([x[8], 0.0]))).astype(int)[::-1])].astype(int)
    late = first[tuple(np.round(canvas.to_px(np.array([x[26], 0.0]))).astype(int)[::-1])].astype(int)
    expect_early = speed_colours_bgr(speed[8], CONFIG.max_speed_mps).astype(int)
    expect_late = speed_colours_bgr(speed[26], CONFIG.max_speed_mps).astype(int)
    assert np.abs(early - expect_early).max() < 40 and np.abs(late - expect_late).max() < 40
    assert np.abs(expect_early - expect_late).max() > 80   # slow and fast look different (8 against 23 m/s)


def test_agents_and_ego_are_drawn_in_their_colours():
    scene = straight_road_scene(with_agent=True)
    image = render_bev_base(scene, CONFIG)
    canvas = BevCanvas(CONFIG)
    col, row = np.round(canvas.to_px(np.array([20.0, 0.4]))).astype(int)
    assert tuple(image[row, col]) == palette.VEHICLE      # the vehicle's fill
    col, row = np.round(canvas.to_px(np.array([1.0, 0.4]))).astype(int)
    assert tuple(image[row, col]) == palette.EGO          # the ego's fill


def test_speed_colours_are_clipped_and_monotone_in_hue_endpoints():
    colours = speed_colours_bgr(np.array([-5.0, 0.0, 30.0, 99.0, np.nan]), 30.0)
    assert np.array_equal(colours[0], colours[1]) and np.array_equal(colours[2], colours[3])
    assert colours[1][0] > colours[1][2] and colours[2][2] > colours[2][0]   # purple slow, yellow fast


def test_the_second_marks_follow_the_time_grid():
    """A dot marks each whole second whatever the step: at 0.25 s, poses 4, 8 and 12 (x = 4, 8, 12 m)."""
    scene = straight_road_scene()
    kwargs = dict(ego_length_m=1.0, ego_width_m=1.0, rear_axle_to_center_m=0.0)
    canvas = BevCanvas(CONFIG)
    base = render_bev_base(scene, CONFIG)
    t = np.arange(1, 13) * 0.25
    drawn = base.copy()
    draw_trajectory_bev(drawn, CONFIG, 4.0 * t, np.zeros(12), np.zeros(12), np.full(12, 4.0), time_s=t, **kwargs)
    # Beside the 3 px line (anti-aliased to about 2.5 px off its axis), 3.5 px off it only a 4 px dot paints.
    off_axis = CONFIG.metres_per_pixel * 3.5

    def painted(x_m):
        row, col = np.round(canvas.to_px(np.array([x_m, off_axis]))).astype(int)[::-1]
        return bool(np.abs(drawn[row, col].astype(int) - base[row, col].astype(int)).sum() > 60)

    assert [painted(x) for x in (4.0, 8.0)] == [True, True]
    assert [painted(x) for x in (2.0, 6.0, 10.0)] == [False, False, False]


def _delta_e(a_bgr, b_bgr) -> float:
    lab = cv2.cvtColor(np.array([[a_bgr, b_bgr]], np.float32) / 255.0, cv2.COLOR_BGR2Lab)[0]
    return float(np.linalg.norm(lab[0] - lab[1]))


def test_the_sqrt_scale_tells_a_crawl_from_a_stop():
    """At 0 and 2 m/s the linear scale's colours are a few CIELAB units apart; the sqrt scale (the default)
    gives the slowest quarter half the colours, and stays monotone and equal at the ends."""
    crawl_linear = _delta_e(*speed_colours_bgr(np.array([0.0, 2.0]), 30.0, "linear"))
    crawl_sqrt = _delta_e(*speed_colours_bgr(np.array([0.0, 2.0]), 30.0, "sqrt"))
    assert crawl_linear < 10.0 < 20.0 < crawl_sqrt
    assert BevConfig().speed_scale == "sqrt" and FrontViewConfig().speed_scale == "sqrt"
    fractions = speed_fraction(np.linspace(0.0, 30.0, 61), 30.0, "sqrt")
    assert np.all(np.diff(fractions) > 0) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert np.isclose(speed_fraction(7.5, 30.0, "sqrt"), 0.5)              # a quarter of the range: half the colours
    for scale in ("linear", "sqrt"):
        ends = speed_colours_bgr(np.array([0.0, 30.0]), 30.0, scale)
        assert np.array_equal(ends, speed_colours_bgr(np.array([0.0, 30.0]), 30.0, "linear"))
    with pytest.raises(ValueError, match="speed scale 'log'"):
        speed_fraction(1.0, 30.0, "log")


def test_the_legend_labels_sit_where_their_speeds_are_drawn():
    """Each tick label's row is where the bar shows its speed's colour, and a label is written there, on
    either scale."""
    for scale in ("linear", "sqrt"):
        image = np.zeros((400, 200, 3), np.uint8)
        draw_speed_legend(image, max_speed_mps=30.0, top_left_px=(8, 18), size_px=(12, 110), scale=scale)
        rows = legend_tick_rows(30.0, scale, 18, 110)
        for value, row in zip(legend_ticks_mps(30.0, scale), rows):
            on_bar = image[min(max(row, 19), 126), 12].astype(int)              # off the frame's anti-aliased edge
            assert np.abs(on_bar - speed_colours_bgr(value, 30.0, scale).astype(int)).max() <= 8, (scale, value)
            assert image[row - 3:row + 5, 23:40].max() > 150, (scale, value)    # the label's text beside it
    assert legend_ticks_mps(30.0, "sqrt") == [0.0, 5.0, 10.0, 20.0, 30.0]
    # 5 m/s on the sqrt scale sits well above 7.5 m/s on the linear one
    assert legend_tick_rows(30.0, "sqrt", 18, 110)[1] < legend_tick_rows(30.0, "linear", 18, 110)[1] - 10
