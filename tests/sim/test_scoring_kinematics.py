"""The scoring kinematics piece by piece on paths whose answers are known in closed form: the filter matrices at
small sizes, the straight-line resampling, the forward fill, the held heading and its reversals, the
longitudinal acceleration and the signed curvature."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from drivemrp.sim.scoring.kinematics import (_forward_fill, _savgol_matrix, given_kinematics, kinematic_maps,
                                             path_heading, resample_to_grid, smoothing_window_steps)

DT_S = 0.1


def test_too_few_samples_give_positions_only():
    for count in (1, 2):
        np.testing.assert_array_equal(_savgol_matrix(count, 5, 2, 0, DT_S), np.eye(count))
        np.testing.assert_array_equal(_savgol_matrix(count, 5, 2, 1, DT_S), np.zeros((count, count)))


@pytest.mark.parametrize("count", [3, 4, 7])
def test_short_grids_still_read_the_slope_and_the_curvature_of_a_polynomial(count):
    t = np.arange(count) * DT_S
    line, parabola = 3.0 + 2.0 * t, 1.5 * t ** 2
    # The window shrinks to the grid (odd): 3 samples for 3 and 4, 5 for 7; a quadratic fit reads both exactly.
    np.testing.assert_allclose(_savgol_matrix(count, 5, 2, 1, DT_S) @ line, np.full(count, 2.0), atol=1e-9)
    np.testing.assert_allclose(_savgol_matrix(count, 5, 2, 2, DT_S) @ parabola, np.full(count, 3.0), atol=1e-8)
    # A linear fit has no second derivative.
    np.testing.assert_array_equal(_savgol_matrix(count, 5, 1, 2, DT_S), np.zeros((count, count)))


def test_an_even_grid_gets_the_odd_window_below_it():
    # Four samples, window 3: inside the grid the quadratic fit over three samples is the central difference,
    # which for a cubic is not its derivative (a window of 4 would give other numbers).
    t = np.arange(4) * DT_S
    cubic = 5.0 * t ** 3
    central = (cubic[2:] - cubic[:-2]) / (2 * DT_S)
    np.testing.assert_allclose((_savgol_matrix(4, 5, 2, 1, DT_S) @ cubic)[1:3], central, rtol=1e-9)


def test_a_polynomial_order_above_the_window_is_capped_below_it():
    t = np.arange(3) * DT_S
    np.testing.assert_allclose(_savgol_matrix(3, 3, 3, 1, DT_S) @ (1.0 + 4.0 * t), np.full(3, 4.0), atol=1e-9)


def test_the_smoothing_window_is_odd_and_at_least_three_steps():
    assert smoothing_window_steps(0.1, 0.2) == 3
    assert smoothing_window_steps(0.1, 0.4) == 5
    assert smoothing_window_steps(0.1, 0.5) == 5
    assert smoothing_window_steps(0.1, 0.05) == 3


def test_two_samples_resample_along_the_straight_line_between_them():
    fine = np.array([1.0, 1.5, 2.0, 3.0])
    np.testing.assert_allclose(resample_to_grid(np.array([1.0, 3.0]), np.array([[10.0, 20.0]]), fine),
                               [[10.0, 12.5, 15.0, 20.0]])


def test_three_samples_resample_along_their_parabola():
    # Not-a-knot through three points is the parabola through them (a straight line would miss the middle).
    source = np.array([0.0, 0.5, 1.0])
    parabola = lambda t: 3.0 * t ** 2 - t  # noqa: E731
    fine = np.linspace(0.0, 1.0, 9)
    np.testing.assert_allclose(resample_to_grid(source, parabola(source), fine), parabola(fine), atol=1e-12)


def test_four_samples_resample_a_cubic_exactly():
    source = np.array([0.0, 0.3, 0.7, 1.0])
    cubic = lambda t: 2.0 * t ** 3 - t ** 2 + 0.5 * t  # noqa: E731
    fine = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(resample_to_grid(source, cubic(source), fine), cubic(fine), atol=1e-12)


def test_forward_fill_carries_the_last_marked_value_and_starts_from_the_initial_one():
    values = jnp.asarray([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])
    mask = jnp.asarray([[False, True, False, False, True, False]])
    np.testing.assert_array_equal(_forward_fill(values, mask, jnp.asarray([[9.0]])), [[9.0, 2.0, 2.0, 2.0, 5.0, 5.0]])
    mask = jnp.asarray([[True, False, True, False, False, False]])
    np.testing.assert_array_equal(_forward_fill(values, mask, jnp.asarray([[9.0]])), [[1.0, 1.0, 3.0, 3.0, 3.0, 3.0]])


def _heading(vx, vy, standstill=0.2, initial=0.0):
    vx, vy = jnp.asarray([vx], jnp.float32), jnp.asarray([vy], jnp.float32)
    heading, cos_h, sin_h, reversing = path_heading(vx, vy, jnp.hypot(vx, vy), initial_rad=initial,
                                                    standstill_speed_mps=standstill)
    return np.asarray(heading[0]), np.asarray(reversing[0])


def test_a_diagonal_path_and_a_turn_through_the_y_axis_are_not_reversing():
    heading, reversing = _heading([0.6, 0.6, 0.6], [0.8, 0.8, 0.8], initial=np.arctan2(0.8, 0.6))
    np.testing.assert_allclose(heading, np.arctan2(0.8, 0.6), atol=1e-6)
    assert not reversing.any()
    # A left turn from heading 0 whose samples pass 84 then 96 degrees: each is 12 degrees off the previous.
    heading, reversing = _heading([0.1, -0.1], [0.995, 0.995], initial=0.0)
    assert not reversing.any()
    np.testing.assert_allclose(heading, np.arctan2([0.995, 0.995], [0.1, -0.1]), atol=1e-6)


def test_a_right_angle_between_samples_is_a_turn_not_a_reversal():
    # "More than 90 degrees" from the previous direction: exactly 90 is still forward.
    _, reversing = _heading([1.0, 0.0], [0.0, 1.0])
    assert not reversing.any()


def test_a_speed_exactly_at_standstill_holds_the_heading():
    heading, _ = _heading([0.25, 0.0, 0.5], [0.0, 0.25, 0.0], standstill=0.25, initial=0.3)
    np.testing.assert_allclose(heading, [0.3, 0.3, 0.0], atol=1e-6)


def test_a_car_backing_along_a_diagonal_keeps_facing_forward():
    # Facing 45 degrees, moving towards 225: the heading stays 45, the samples are reversing.
    back = -np.sqrt(0.5)
    heading, reversing = _heading([back, back], [back, back], initial=np.pi / 4)
    np.testing.assert_allclose(heading, np.pi / 4, atol=1e-6)
    assert reversing.all()


def test_three_reversals_end_reversing():
    # Forward, back, forward, back: the parity of the flips, not their count modulo anything else.
    _, reversing = _heading([1.0, -1.0, 1.0, -1.0], [0.0, 0.0, 0.0, 0.0])
    assert reversing.tolist() == [False, True, False, True]


def _kinematics(x, y, **kwargs):
    """Kinematics of one path sampled every DT_S on the real filter maps, rows from 0."""
    maps = jnp.asarray(kinematic_maps(len(x), 0, DT_S, 0.5, 2))
    return {k: np.asarray(v[0]) for k, v in given_kinematics(
        maps, jnp.asarray([x], jnp.float32), jnp.asarray([y], jnp.float32), standstill_speed_mps=0.2,
        curvature_min_speed_mps=kwargs.pop("curvature_min_speed_mps", 0.5), **kwargs).items()}


def test_acceleration_and_jerk_along_a_slanted_straight_path_are_the_path_s():
    t = np.arange(31) * DT_S
    s = 5.0 * t + 0.5 * 2.0 * t ** 2                     # 2 m/s2 along a line 60 degrees from x
    direction = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    kin = _kinematics(s * direction[0], s * direction[1], initial_heading_rad=np.pi / 3)
    np.testing.assert_allclose(kin["accel_lon_mps2"], 2.0, atol=2e-3)
    np.testing.assert_allclose(kin["accel_lat_mps2"], 0.0, atol=2e-3)
    s = 5.0 * t + 3.0 * t ** 3 / 6                       # jerk 3 m/s3 along the same line
    kin = _kinematics(s * direction[0], s * direction[1], initial_heading_rad=np.pi / 3)
    np.testing.assert_allclose(kin["jerk_lon_mps3"][4:-4], 3.0, atol=0.02)


@pytest.mark.parametrize("speed_mps", [0.6, 8.0])
def test_curvature_of_a_circle_is_one_over_its_radius_signed_by_the_turn(speed_mps):
    radius = 2.0 if speed_mps < 1.0 else 40.0
    t = np.arange(31) * DT_S
    angle = speed_mps * t / radius
    left = _kinematics(radius * np.sin(angle), radius * (1 - np.cos(angle)))        # counter-clockwise
    right = _kinematics(radius * np.sin(angle), -radius * (1 - np.cos(angle)))
    np.testing.assert_allclose(left["curvature_per_m"][3:-3], 1 / radius, rtol=2e-3)
    np.testing.assert_allclose(right["curvature_per_m"][3:-3], -1 / radius, rtol=2e-3)


def test_a_path_that_never_moves_keeps_heading_zero_by_default():
    kin = _kinematics(np.zeros(11), np.zeros(11))
    np.testing.assert_array_equal(kin["heading_rad"], 0.0)
    np.testing.assert_array_equal(kin["curvature_per_m"], 0.0)


def test_a_given_heading_reverses_only_when_the_path_runs_against_it():
    t = np.arange(21) * DT_S
    heading = jnp.zeros((1, 21), jnp.float32)
    forward = _kinematics(3.0 * t, np.zeros(21), heading_rad=heading)
    backward = _kinematics(-3.0 * t, np.zeros(21), heading_rad=heading)
    standing = _kinematics(np.zeros(21), np.zeros(21), heading_rad=heading)
    assert not forward["reversing"].any() and backward["reversing"].all() and not standing["reversing"].any()
    # Facing 80 degrees while the path runs towards 160 (80 degrees off: a slide, not a reversal).
    facing = jnp.full((1, 21), np.deg2rad(80.0), jnp.float32)
    slide = _kinematics(3.0 * t * np.cos(np.deg2rad(160.0)), 3.0 * t * np.sin(np.deg2rad(160.0)), heading_rad=facing)
    assert not slide["reversing"].any()


def test_curvature_is_zero_at_the_minimum_speed_itself():
    # Hand-made maps (dt 1 s, central differences) give a speed of exactly 1 m/s on the unit circle's chords.
    num = 3
    identity = np.eye(num)
    velocity = np.array([[-1.0, 1.0, 0.0], [-0.5, 0.0, 0.5], [0.0, -1.0, 1.0]])
    accel = np.array([[1.0, -2.0, 1.0]] * 3)
    maps = jnp.asarray(np.stack([identity, velocity, accel, np.zeros((num, num))]), jnp.float32)
    x, y = jnp.asarray([[0.0, 1.0, 2.0]]), jnp.asarray([[0.0, 0.0, 1.0]])
    kin = given_kinematics(maps, x, y, standstill_speed_mps=0.1, curvature_min_speed_mps=1.0)
    speeds = np.asarray(jnp.hypot(*(jnp.einsum("fs,ms->mf", maps[1], v) for v in (x, y))))[0]
    assert speeds[0] == 1.0
    assert float(kin["curvature_per_m"][0, 0]) == 0.0          # exactly at the minimum: not read
    assert float(kin["curvature_per_m"][0, 2]) != 0.0          # above it (speed 1.41): read


def test_backing_at_exactly_the_standstill_speed_is_not_reversing():
    # Hand-made maps (dt 1 s, differences): the path backs at exactly 0.2 m/s against a given heading of 0.
    num = 3
    velocity = np.array([[-1.0, 1.0, 0.0], [-0.5, 0.0, 0.5], [0.0, -1.0, 1.0]])
    maps = jnp.asarray(np.stack([np.eye(num), velocity, np.zeros((num, num)), np.zeros((num, num))]), jnp.float32)
    x, y = jnp.asarray([[0.0, -0.2, -0.4]], jnp.float32), jnp.zeros((1, num), jnp.float32)
    at = given_kinematics(maps, x, y, heading_rad=jnp.zeros((1, num)), standstill_speed_mps=0.2,
                          curvature_min_speed_mps=0.5)
    faster = given_kinematics(maps, 2 * x, y, heading_rad=jnp.zeros((1, num)), standstill_speed_mps=0.2,
                              curvature_min_speed_mps=0.5)
    assert not np.asarray(at["reversing"]).any() and np.asarray(faster["reversing"]).all()
