"""Abnormal acceleration and deceleration: longitudinal acceleration beyond a threshold, sustained.

Semantics: samples are ``dt`` apart; a run of ``k`` consecutive samples over
the threshold lasts ``k * dt`` seconds, and the rule fires when a run lasts at
least ``min_duration_s``: ``k = ceil(min_duration_s / dt)`` samples (5 for 0.5 s
at 0.1 s, 3 at 0.2 s: rounding up, so a run is never shorter than promised on
any grid). Bounds are strict, as nuPlan's (``a > 2.40`` and ``a < -4.05``).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from drivemrp.sim.rules.results import LongitudinalResult


def run_lengths(mask):
    """For each position, the length of the run of True ending there (0 where False); last axis.

    The index of the last False at or before each position is a running maximum, computed by
    doubling (log2(n) shifted maxima of the whole array): on CPU this is several times faster than
    ``lax.cummax``, which XLA lowers to a windowed reduction of quadratic cost.
    """
    steps = jnp.arange(mask.shape[-1])
    last_false = jnp.where(mask, -1, steps)
    shift = 1
    while shift < mask.shape[-1]:
        shifted = jnp.pad(last_false[..., :-shift], [(0, 0)] * (mask.ndim - 1) + [(shift, 0)], constant_values=-1)
        last_false = jnp.maximum(last_false, shifted)
        shift *= 2
    return jnp.where(mask, steps - last_false, 0)


def sustained(mask, min_samples: int):
    """Per row: whether a run of ``min_samples`` True exists, the start index of the first such run
    (-1 if none) and the longest run length."""
    run = run_lengths(mask)
    reached = run >= min_samples
    fired = reached.any(-1)
    first_end = jnp.argmax(reached, axis=-1)
    start = jnp.where(fired, first_end - min_samples + 1, -1)
    return fired, start, run.max(-1)


def min_run_samples(min_duration_s: float, dt_s: float) -> int:
    """Samples a run needs to last ``min_duration_s`` on a ``dt_s`` grid (rounded up; the 1e-6 absorbs float
    error, so 0.5 / 0.1 is 5, not 6)."""
    return max(1, math.ceil(min_duration_s / dt_s - 1e-6))


def check_longitudinal(accel_lon_mps2, *, dt_s: float, max_accel_mps2: float, min_accel_mps2: float,
                       min_duration_s: float):
    """Args: accel_lon_mps2 (N, F). Returns :class:`LongitudinalResult` (N,)."""
    samples = min_run_samples(min_duration_s, dt_s)
    accel_fired, accel_start, accel_run = sustained(accel_lon_mps2 > max_accel_mps2, samples)
    decel_fired, decel_start, decel_run = sustained(accel_lon_mps2 < min_accel_mps2, samples)
    return LongitudinalResult(abnormal_acceleration=accel_fired, abnormal_deceleration=decel_fired,
                              peak_accel_mps2=accel_lon_mps2.max(-1), peak_decel_mps2=accel_lon_mps2.min(-1),
                              accel_over_s=accel_run * dt_s, decel_over_s=decel_run * dt_s,
                              accel_start_step=accel_start, decel_start_step=decel_start)
