"""Quintic and quartic polynomial profiles, solved and evaluated in closed form (JAX).

A quintic meets position, velocity and acceleration at both ends of a
duration T (the 6x6 boundary-value system, solved analytically); a quartic
meets position, velocity and acceleration at the start and velocity and
acceleration at the end (a speed target with free final position).
Coefficients are ``(..., 6)`` in increasing power (a quartic has ``c5 = 0``).

After T a profile holds: it continues at its final velocity with zero
acceleration (final accelerations are 0 for every target this project
builds, so the hold is C1 and the analytic jerk is 0 there).
"""

from __future__ import annotations

import jax.numpy as jnp


def quintic_coefficients(p0, v0, a0, p1, v1, a1, duration_s):
    """Coefficients ``(..., 6)`` of p(t) with p, p', p'' given at t = 0 and t = T (all broadcast)."""
    T = duration_s
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T ** 2) / (2 * T ** 3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T ** 2) / (2 * T ** 4)
    c5 = (12 * dp - 6 * (v1 + v0) * T - (a0 - a1) * T ** 2) / (2 * T ** 5)
    c0, c1, c2 = jnp.broadcast_arrays(p0, v0, a0 / 2)
    return jnp.stack(jnp.broadcast_arrays(c0, c1, c2, c3, c4, c5), axis=-1)


def quartic_coefficients(p0, v0, a0, v1, a1, duration_s):
    """Coefficients ``(..., 6)`` (``c5 = 0``) with p, p', p'' at t = 0 and p', p'' at t = T."""
    T = duration_s
    dv = v1 - v0 - a0 * T
    da = a1 - a0
    c4 = (da * T - 2 * dv) / (4 * T ** 3)
    c3 = (da - 12 * c4 * T ** 2) / (6 * T)
    zero = jnp.zeros_like(c4)
    return jnp.stack(jnp.broadcast_arrays(p0, v0, a0 / 2, c3, c4, zero), axis=-1)


def _powers(t, coefficients):
    c = [coefficients[..., k, None] for k in range(6)]
    position = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    velocity = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
    accel = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
    jerk = 6 * c[3] + t * (24 * c[4] + t * 60 * c[5])
    return position, velocity, accel, jerk


def evaluate(coefficients, duration_s, time_s):
    """Position, velocity, acceleration and jerk at ``time_s``.

    Args:
      coefficients: (..., 6); duration_s: (...); time_s: (T,) sample times >= 0.
    Returns: four arrays (..., T). Past ``duration_s`` the profile holds its final velocity.
    """
    T = duration_s[..., None]
    t_in = jnp.minimum(time_s, T)
    position, velocity, accel, jerk = _powers(t_in, coefficients)
    beyond = time_s > T
    end_position, end_velocity, _, _ = _powers(T, coefficients)
    position = jnp.where(beyond, end_position + end_velocity * (time_s - T), position)
    velocity = jnp.where(beyond, end_velocity, velocity)
    accel = jnp.where(beyond, 0.0, accel)
    jerk = jnp.where(beyond, 0.0, jerk)
    return position, velocity, accel, jerk
