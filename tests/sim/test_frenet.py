import jax
import jax.numpy as jnp
import numpy as np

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
