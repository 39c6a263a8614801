"""The logged-future candidate: least squares for a drive that goes on, an exact stop for one that ends standing."""

import numpy as np
import pytest

from drivemrp.sim.synthesis.logged_future import fit_logged_future, stop_time_s
from drivemrp.sim.synthesis.polynomials import evaluate

T = np.arange(1, 31) * 0.1


def _profiles(fit, s0, v0, a0, d0, d_dot0):
    s_c, d_c, duration = fit
    times = np.r_[0.0, T]
    s = evaluate(np.r_[s0, v0, a0 / 2, s_c][None], np.array([duration]), times)
    d = evaluate(np.r_[d0, d_dot0, 0.0, d_c][None], np.array([duration]), times)
    return [np.asarray(v)[0] for v in s], [np.asarray(v)[0] for v in d]


def test_a_drive_that_goes_on_is_followed_sample_by_sample():
    s_log = 8.0 * T + 0.4 * T ** 2 - 0.05 * T ** 3        # speeding up, then easing off
    d_log = 0.6 * (1 - np.cos(np.pi * T / 3.0))            # a gentle swerve to the left
    assert stop_time_s(T, s_log, d_log, 0.3) is None
    fit = fit_logged_future(T, s_log, d_log, s0=0.0, s_dot0=8.0, s_ddot0=0.8, d0=0.0, d_dot0=0.0, stop_s=None)
    assert fit[2] == pytest.approx(3.0)
    s, d = _profiles(fit, 0.0, 8.0, 0.8, 0.0, 0.0)
    # d(t) starts with zero lateral acceleration (the t0 state has none), the swerve with 0.66 m/s^2: 5 cm.
    assert np.abs(s[0][1:] - s_log).max() < 0.02 and np.abs(d[0][1:] - d_log).max() < 0.05


def test_a_drive_that_ends_standing_stops_and_holds_without_creeping_back():
    rng = np.random.default_rng(0)
    v0, stop = 5.0, 2.0
    moving = np.minimum(T, stop)
    s_log = v0 * moving - v0 / (2 * stop) * moving ** 2 + rng.normal(0, 0.01, T.shape) * (T > stop)
    d_log = 0.2 + rng.normal(0, 0.01, T.shape) * (T > stop)   # centimetre jitter while standing
    found = stop_time_s(T, s_log, d_log, 0.3)
    assert found == pytest.approx(stop, abs=0.21)
    fit = fit_logged_future(T, s_log, d_log, s0=0.0, s_dot0=v0, s_ddot0=-v0 / stop, d0=0.2, d_dot0=0.0, stop_s=found)
    s, d = _profiles(fit, 0.0, v0, -v0 / stop, 0.2, 0.0)
    assert (s[1] >= -1e-6).all()                              # never reverses
    assert np.abs(s[1][1:][T >= found + 0.05]).max() < 1e-6   # stands still after the stop
    assert np.abs(d[1][1:][T >= found + 0.05]).max() < 1e-6   # and does not slide sideways
    assert s[0][-1] == pytest.approx(v0 * stop / 2, abs=0.05)
    # A least-squares quintic over the whole horizon cannot stand: it creeps or reverses after the stop.
    free = fit_logged_future(T, s_log, d_log, s0=0.0, s_dot0=v0, s_ddot0=-v0 / stop, d0=0.2, d_dot0=0.0, stop_s=None)
    s_free, _ = _profiles(free, 0.0, v0, -v0 / stop, 0.2, 0.0)
    assert np.abs(s_free[1][1:][T > stop + 0.2]).max() > 0.05


def test_stop_time_needs_rest_until_the_horizon():
    go = np.r_[np.full(10, 0.0), np.cumsum(np.full(20, 0.3))]  # standing 1 s, then driving off
    assert stop_time_s(T, go, np.zeros(30), 0.3) is None
    standing = np.zeros(30)
    assert stop_time_s(T, standing, standing, 0.3) == 0.0
