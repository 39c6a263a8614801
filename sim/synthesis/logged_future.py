"""The ego's logged future as one candidate: Frenet polynomials from the t0 state that follow the log.

Per axis the candidate is a quintic whose first three coefficients are the t0
state (position, velocity, half the acceleration), so it starts where and how
the ego is. Two cases:

- The drive goes on: c3..c5 are fitted to every logged sample by least
  squares over the horizon, which keeps its shape (a slow-down, a swerve), not
  only where it ends.
- The drive ends standing (the logged speed falls below ``stop_speed_mps`` and
  stays below it to the horizon): the quintic reaches the logged stop point
  with zero velocity and acceleration at that time and holds there. A
  least-squares quintic cannot stand still: it would creep or reverse, and its
  lateral part would keep moving while the ego barely does, which reads as a
  sideways slide (unbounded path curvature) and makes a plain stop infeasible.
"""

from __future__ import annotations

import numpy as np


def _stop_coefficients(p0: float, v0: float, a0: float, p1: float, duration_s: float) -> np.ndarray:
    """c3, c4, c5 of the quintic from (p0, v0, a0) to (p1, 0, 0) over ``duration_s`` (closed form)."""
    T, dp = duration_s, p1 - p0
    return np.array([(20 * dp - 12 * v0 * T - 3 * a0 * T ** 2) / (2 * T ** 3),
                     (-30 * dp + 16 * v0 * T + 3 * a0 * T ** 2) / (2 * T ** 4),
                     (12 * dp - 6 * v0 * T - a0 * T ** 2) / (2 * T ** 5)])


def stop_time_s(time_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, stop_speed_mps: float) -> float | None:
    """When the logged drive (positions ``(F,)`` at ``time_s (F,)``, t0 at the origin) comes to rest for good:
    the first sample from which the speed between samples stays below ``stop_speed_mps``; None if it never does."""
    t = np.r_[0.0, time_s]
    speed = np.hypot(np.diff(np.r_[0.0, x_m]), np.diff(np.r_[0.0, y_m])) / np.diff(t)      # (F,)
    moving = np.flatnonzero(speed >= stop_speed_mps)
    if len(moving) == len(speed):
        return None
    first_still = 0 if not len(moving) else moving[-1] + 1
    return float(t[first_still]) if first_still < len(speed) else None


def fit_logged_future(time_s: np.ndarray, s_m: np.ndarray, d_m: np.ndarray, *, s0: float, s_dot0: float,
                      s_ddot0: float, d0: float, d_dot0: float, stop_s: float | None):
    """Higher coefficients of s(t) and d(t) for a logged future sampled at ``time_s (F,)`` with Frenet
    ``s_m, d_m (F,)``, given the t0 state. Returns ``(s c3..c5, d c3..c5, duration_s)``; the profiles hold
    after ``duration_s`` (the stop time, else the horizon)."""
    t = np.asarray(time_s, np.float64)
    if stop_s is not None:
        duration = max(stop_s, float(t[0]))
        at_stop = int(np.argmin(np.abs(t - duration)))
        # Where it stands: the mean of the samples at rest (they jitter by centimetres).
        s_end, d_end = float(np.mean(s_m[at_stop:])), float(np.mean(d_m[at_stop:]))
        return (_stop_coefficients(s0, s_dot0, s_ddot0, s_end, duration),
                _stop_coefficients(d0, d_dot0, 0.0, d_end, duration), duration)
    basis = np.stack([t ** 3, t ** 4, t ** 5], -1)                                          # (F, 3)
    start_s = s0 + s_dot0 * t + s_ddot0 / 2 * t ** 2
    start_d = d0 + d_dot0 * t
    return (np.linalg.lstsq(basis, s_m - start_s, rcond=None)[0],
            np.linalg.lstsq(basis, d_m - start_d, rcond=None)[0], float(t[-1]))
