"""The feasibility filter: physically implausible candidates are dropped (not a risk label).

Limits (``configs/rules.yaml``): total acceleration, jerk magnitude and path
curvature within bounds, and no reversing (the progress along the reference
never negative). The first broken limit, in that order, is the drop reason.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp

from drivemrp.sim.rules.results import FeasibilityResult


class Infeasible(enum.IntEnum):
    FEASIBLE = 0
    ACCELERATION = 1
    JERK = 2
    CURVATURE = 3
    REVERSING = 4


def check_feasibility(kinematics: dict, progress_rate_mps, *, max_accel_mps2: float, max_jerk_mps3: float,
                      max_curvature_per_m: float, allow_reversing: bool):
    """Args: kinematics dict of (N, F) arrays (frenet_to_cartesian); progress_rate_mps (N, F).
    Returns :class:`FeasibilityResult` (N,): feasible, reason (Infeasible), max_abs_accel_mps2, max_jerk_mps3,
    max_curvature_per_m."""
    total_accel = jnp.hypot(kinematics["accel_lon_mps2"], kinematics["accel_lat_mps2"]).max(-1)
    jerk = kinematics["jerk_mps3"].max(-1)
    curvature = jnp.abs(kinematics["curvature_per_m"]).max(-1)
    reversing = (progress_rate_mps < -1e-3).any(-1) & (not allow_reversing)
    reason = jnp.where(total_accel > max_accel_mps2, Infeasible.ACCELERATION,
             jnp.where(jerk > max_jerk_mps3, Infeasible.JERK,
             jnp.where(curvature > max_curvature_per_m, Infeasible.CURVATURE,
             jnp.where(reversing, Infeasible.REVERSING, Infeasible.FEASIBLE))))
    return FeasibilityResult(feasible=reason == Infeasible.FEASIBLE, reason=reason.astype(jnp.int32),
                             max_abs_accel_mps2=total_accel, max_jerk_mps3=jerk, max_curvature_per_m=curvature)
