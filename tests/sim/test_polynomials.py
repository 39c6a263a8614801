import jax
import jax.numpy as jnp
import numpy as np
import pytest

from drivemrp.sim.synthesis.polynomials import evaluate, quartic_coefficients, quintic_coefficients



def _random_boundary(rng, shape):
    return [rng.uniform(-5, 5, shape) for _ in range(6)] + [rng.uniform(0.5, 4.0, shape)]


@pytest.mark.parametrize("shape", [(), (3,), (3, 4)])
def test_quintic_matches_the_6x6_boundary_value_solve(shape):
    rng = np.random.default_rng(0)
    p0, v0, a0, p1, v1, a1, T = _random_boundary(rng, shape)
    coefficients = np.asarray(quintic_coefficients(p0, v0, a0, p1, v1, a1, T))
    assert coefficients.shape == shape + (6,)
    flat = coefficients.reshape(-1, 6)
    for i, (P0, V0, A0, P1, V1, A1, D) in enumerate(zip(*(np.ravel(x) for x in (p0, v0, a0, p1, v1, a1, T)))):
        rows = [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                [1, D, D ** 2, D ** 3, D ** 4, D ** 5],
                [0, 1, 2 * D, 3 * D ** 2, 4 * D ** 3, 5 * D ** 4],
                [0, 0, 2, 6 * D, 12 * D ** 2, 20 * D ** 3]]
        expected = np.linalg.solve(np.array(rows), np.array([P0, V0, A0, P1, V1, A1]))
        np.testing.assert_allclose(flat[i], expected, rtol=2e-4, atol=2e-4)


def test_boundary_conditions_to_1e6_in_float64():
    with jax.enable_x64(True):
        rng = np.random.default_rng(1)
        p0, v0, a0, p1, v1, a1, T = (jnp.asarray(x, dtype=jnp.float64) for x in _random_boundary(rng, (200,)))
        c = quintic_coefficients(p0, v0, a0, p1, v1, a1, T)
        t = jnp.stack([jnp.zeros_like(T), T], -1)
        pos, vel, acc, _ = (jnp.take_along_axis(x, jnp.arange(2)[None], -1) for x in
                            jax.vmap(lambda cc, tt, ts: evaluate(cc, tt + 1.0, ts))(c, T, t))
        for got, want in ((pos, (p0, p1)), (vel, (v0, v1)), (acc, (a0, a1))):
            np.testing.assert_allclose(got[:, 0], want[0], atol=1e-6)
            np.testing.assert_allclose(got[:, 1], want[1], atol=1e-6)
        q = quartic_coefficients(p0, v0, a0, v1, a1, T)
        pos, vel, acc, _ = jax.vmap(lambda cc, tt, ts: evaluate(cc, tt + 1.0, ts))(q, T, t)
        np.testing.assert_allclose(pos[:, 0], p0, atol=1e-6)
        np.testing.assert_allclose(vel[:, 0], v0, atol=1e-6)
        np.testing.assert_allclose(acc[:, 0], a0, atol=1e-6)
        np.testing.assert_allclose(vel[:, 1], v1, atol=1e-6)
        np.testing.assert_allclose(acc[:, 1], a1, atol=1e-6)


def test_analytic_derivatives_match_finite_differences():
    with jax.enable_x64(True):
        rng = np.random.default_rng(2)
        p0, v0, a0, p1, v1, a1, T = (jnp.asarray(x, dtype=jnp.float64) for x in _random_boundary(rng, (50,)))
        c = quintic_coefficients(p0, v0, a0, p1, v1, 0.0 * a1, T)
        h = 1e-4
        t = jnp.linspace(0.0, 5.0, 101)
        pos, vel, acc, jerk = evaluate(c, T, t)
        pos_p, vel_p, acc_p, _ = evaluate(c, T, t + h)
        pos_m, vel_m, acc_m, _ = evaluate(c, T, t - h)
        interior = np.abs(np.asarray(t)[None] - np.asarray(T)[:, None]) > 2 * h  # skip the kink at T
        for analytic, upper, lower in ((vel, pos_p, pos_m), (acc, vel_p, vel_m), (jerk, acc_p, acc_m)):
            fd = (upper - lower) / (2 * h)
            np.testing.assert_allclose(np.asarray(analytic)[interior], np.asarray(fd)[interior], rtol=1e-5, atol=1e-5)


def test_hold_after_duration_keeps_final_velocity():
    c = quintic_coefficients(0.0, 10.0, 0.0, 20.0, 5.0, 0.0, 2.0)
    pos, vel, acc, jerk = evaluate(c, jnp.asarray(2.0), jnp.asarray([2.0, 2.5, 3.0]))
    np.testing.assert_allclose(pos, [20.0, 22.5, 25.0], atol=1e-4)
    np.testing.assert_allclose(vel, [5.0, 5.0, 5.0], atol=1e-4)
    np.testing.assert_allclose(acc[1:], [0.0, 0.0])
