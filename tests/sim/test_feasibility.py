"""The feasibility filter on hand-made kinematics: each limit just under, exactly on and just over, the
order of the drop reasons, and every output field."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from drivemrp.sim.rules.feasibility import Infeasible, check_feasibility

LIMITS = {"max_accel_mps2": 8.0, "max_jerk_mps3": 25.0, "max_curvature_per_m": 0.3}
FRAMES = 6


def _kinematics(lon=0.0, lat=0.0, jerk=0.0, curvature=0.0, at=3):
    """One candidate, quiet except at frame ``at``."""
    fields = {"accel_lon_mps2": lon, "accel_lat_mps2": lat, "jerk_mps3": jerk, "curvature_per_m": curvature}
    out = {}
    for name, value in fields.items():
        row = np.zeros((1, FRAMES), np.float32)
        row[0, at] = value
        out[name] = jnp.asarray(row)
    return out


def _check(kinematics, progress=None, allow_reversing=False):
    progress = jnp.ones((1, FRAMES)) if progress is None else jnp.asarray(progress, jnp.float32)[None]
    out = check_feasibility(kinematics, progress, allow_reversing=allow_reversing, **LIMITS)
    return {k: np.asarray(v)[0] for k, v in dataclasses.asdict(out).items()}


@pytest.mark.parametrize("kinematics, reason", [
    (_kinematics(lon=7.99), Infeasible.FEASIBLE),
    (_kinematics(lon=8.0), Infeasible.FEASIBLE),               # on the bound: allowed (strictly greater drops)
    (_kinematics(lon=8.01), Infeasible.ACCELERATION),
    (_kinematics(lon=-8.01), Infeasible.ACCELERATION),         # braking counts: the magnitude
    (_kinematics(lon=6.0, lat=5.0), Infeasible.FEASIBLE),      # the total: hypot(6, 5) = 7.81
    (_kinematics(lon=6.0, lat=5.4), Infeasible.ACCELERATION),  # hypot(6, 5.4) = 8.07
    (_kinematics(lat=-8.01), Infeasible.ACCELERATION),
    (_kinematics(jerk=24.99), Infeasible.FEASIBLE),
    (_kinematics(jerk=25.0), Infeasible.FEASIBLE),
    (_kinematics(jerk=25.01), Infeasible.JERK),
    (_kinematics(curvature=0.299), Infeasible.FEASIBLE),
    (_kinematics(curvature=0.3), Infeasible.FEASIBLE),
    (_kinematics(curvature=0.301), Infeasible.CURVATURE),
    (_kinematics(curvature=-0.301), Infeasible.CURVATURE),     # turning right bends as much
    (_kinematics(lon=9.0, jerk=30.0, curvature=0.5), Infeasible.ACCELERATION),   # the first broken limit
    (_kinematics(jerk=30.0, curvature=0.5), Infeasible.JERK),
], ids=lambda v: getattr(v, "name", None) or "")
def test_each_limit_just_under_on_and_over(kinematics, reason):
    out = _check(kinematics)
    assert out["reason"] == int(reason)
    assert bool(out["feasible"]) == (reason == Infeasible.FEASIBLE)


def test_reported_values_are_the_peaks():
    kinematics = _kinematics(lon=3.0, lat=-4.0, jerk=-7.0, curvature=-0.2)
    kinematics["jerk_mps3"] = kinematics["jerk_mps3"].at[0, 1].set(5.0)
    out = _check(kinematics)
    assert out["max_abs_accel_mps2"] == pytest.approx(5.0)
    assert out["max_jerk_mps3"] == pytest.approx(5.0)   # the jerk magnitude's peak, as the kernel stores it
    assert out["max_curvature_per_m"] == pytest.approx(0.2)


def test_reversing_is_dropped_last_and_only_when_not_allowed():
    backwards = np.ones(FRAMES)
    backwards[4] = -0.002
    assert _check(_kinematics(), backwards)["reason"] == Infeasible.REVERSING
    assert _check(_kinematics(), backwards, allow_reversing=True)["reason"] == Infeasible.FEASIBLE
    creeping = np.ones(FRAMES)
    creeping[4] = -0.0009                                  # within the 1 mm/s the progress rate may wobble
    assert _check(_kinematics(), creeping)["reason"] == Infeasible.FEASIBLE
    on_the_bound = np.ones(FRAMES)
    on_the_bound[4] = -1e-3                                # exactly -1 mm/s: not yet reversing (strictly below)
    assert _check(_kinematics(), on_the_bound)["reason"] == Infeasible.FEASIBLE
    assert _check(_kinematics(curvature=0.5), backwards)["reason"] == Infeasible.CURVATURE


def test_candidates_are_judged_apart():
    kinematics = {k: jnp.concatenate([a, jnp.zeros_like(a)]) for k, a in _kinematics(jerk=30.0).items()}
    out = check_feasibility(kinematics, jnp.ones((2, FRAMES)), allow_reversing=False, **LIMITS)
    assert np.asarray(out.reason).tolist() == [Infeasible.JERK, Infeasible.FEASIBLE]
    assert np.asarray(out.reason).dtype == np.int32


def test_drop_reason_codes_are_the_stored_ones():
    """The codes batch files and stats store (0 feasible, then the limits in their order)."""
    assert {reason.name: int(reason) for reason in Infeasible} == {"FEASIBLE": 0, "ACCELERATION": 1, "JERK": 2,
                                                                  "CURVATURE": 3, "REVERSING": 4}
