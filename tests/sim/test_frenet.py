import jax
import jax.numpy as jnp
import numpy as np
import pytest

from drivemrp.sim.synthesis.frenet import build_reference_path, frenet_to_cartesian, project_to_path
from drivemrp.sim.synthesis.polynomials import evaluate, quintic_coefficients


def _arc_lane(radius=60.0, length=120.0, points=40):
    angle = np.linspace(0, length / radius, points)
    return np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle))], -1)


def test_reference_of_an_arc_has_its_curvature_and_lies_on_it():
    lane = _arc_lane()
    xy, heading, curvature, length = build_reference_path(lane, np.ones(len(lane), bool), start_s_m=0.0,
                                                          step_m=0.5, num_points=200)
    assert abs(length - 120.0) < 0.1
    radial = np.hypot(xy[:, 0], xy[:, 1] - 60.0)
    np.testing.assert_allclose(radial[:200], 60.0, atol=0.05)
    np.testing.assert_allclose(curvature[5:190], 1 / 60.0, rtol=0.02)
    s, d = project_to_path(xy, heading, 0.5, np.array([[0.0, 0.0], xy[100] + [0.0, 0.0]]))
    np.testing.assert_allclose(s, [0.0, 50.0], atol=1e-6)


def test_cartesian_kinematics_match_finite_differences_on_a_curve():
    """Analytic speed, acceleration, jerk and curvature of Frenet motion vs differences of positions."""
    with jax.enable_x64(True):
        lane = _arc_lane(radius=40.0, length=150.0, points=80)
        xy, heading, curvature, _ = build_reference_path(lane, np.ones(len(lane), bool), start_s_m=0.0,
                                                         step_m=0.25, num_points=600)
        xy, heading, curvature = (jnp.asarray(a) for a in (xy, heading, curvature))
        s_c = quintic_coefficients(5.0, 8.0, 0.5, 40.0, 10.0, 0.0, 3.0)
        d_c = quintic_coefficients(0.2, 0.0, 0.0, 2.5, 0.0, 0.0, 3.0)
        h = 1e-3
        t = jnp.linspace(0.2, 2.8, 27)

        def at(times):
            s = evaluate(s_c, jnp.asarray(3.0), times)
            d = evaluate(d_c, jnp.asarray(3.0), times)
            return frenet_to_cartesian(xy, heading, curvature, 0.25, s, d)

        now, plus, minus = at(t), at(t + h), at(t - h)
        vx = (plus["x_m"] - minus["x_m"]) / (2 * h)
        vy = (plus["y_m"] - minus["y_m"]) / (2 * h)
        np.testing.assert_allclose(np.hypot(vx, vy), now["speed_mps"], rtol=2e-3)
        np.testing.assert_allclose(np.arctan2(vy, vx), now["heading_rad"], atol=2e-3)
        # Longitudinal acceleration = d(speed)/dt; curvature = d(heading)/ds.
        accel_fd = (plus["speed_mps"] - minus["speed_mps"]) / (2 * h)
        np.testing.assert_allclose(now["accel_lon_mps2"], accel_fd, atol=2e-2)
        yaw_rate = (plus["heading_rad"] - minus["heading_rad"]) / (2 * h)
        np.testing.assert_allclose(now["curvature_per_m"], yaw_rate / now["speed_mps"], atol=2e-3)
        jerk_fd = (plus["accel_lon_mps2"] - minus["accel_lon_mps2"]) / (2 * h)
        np.testing.assert_allclose(now["jerk_lon_mps3"], jerk_fd, atol=5e-2)
        lat_fd = now["speed_mps"] * yaw_rate
        np.testing.assert_allclose(now["accel_lat_mps2"], lat_fd, atol=2e-2)


@pytest.mark.parametrize("curvature", [0.0, 0.02, 0.05, 0.1])
def test_newton_projection_from_a_guess_equals_the_nearest_sample_projection(curvature):
    """project_near_jax (the scoring kernel's) against project_to_path (a k-d tree): arcs down to a 10 m
    radius, points up to 6 m off the line, guesses up to 5 m off."""
    from drivemrp.sim.synthesis.frenet import project_near_jax

    rng = np.random.default_rng(0)
    s = np.linspace(0, 200, 401)
    lane = np.stack([s, np.zeros_like(s)], -1) if curvature == 0 else \
        np.stack([np.sin(curvature * s) / curvature, (1 - np.cos(curvature * s)) / curvature], -1)
    xy, heading, kappa, _ = build_reference_path(lane, np.ones(len(lane), bool), start_s_m=0.0, step_m=0.5,
                                                 num_points=400)
    index = rng.integers(40, 300, 2000)
    offset = rng.uniform(-6, 6, 2000)
    points = xy[index] + offset[:, None] * np.stack([-np.sin(heading[index]), np.cos(heading[index])], -1)
    s_ref, d_ref = project_to_path(xy, heading, 0.5, points)
    guess = s_ref + rng.uniform(-5, 5, 2000)
    s_new, d_new = project_near_jax(jnp.asarray(xy, jnp.float32), jnp.asarray(heading, jnp.float32),
                                    jnp.asarray(kappa, jnp.float32), 0.5, jnp.asarray(points, jnp.float32),
                                    jnp.asarray(guess, jnp.float32))
    np.testing.assert_allclose(np.asarray(s_new), s_ref, atol=2e-3)
    np.testing.assert_allclose(np.asarray(d_new), d_ref, atol=2e-3)
