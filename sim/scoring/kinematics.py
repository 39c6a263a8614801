"""Given poses -> kinematics on the rules' grid, without any refit.

Two linear steps, then the nonlinear rest (shape symbols: ``M`` trajectories, ``Ts`` given samples, ``Tf``
samples of the fine grid, which is the rules' ``dt_s`` grid over the span the samples cover, trimmed to what the
kept rows read; ``Tk`` the kept rows, t0 and the scored steps):

1. **Resampling** (:func:`resample_to_grid`, on the host): an interpolating cubic spline through the given
   samples (``scipy.interpolate.CubicSpline``, not-a-knot ends; two samples give a straight line), read at the
   fine grid. It passes through every given pose exactly; nothing is extrapolated: fine samples outside the
   given span are not scored. The spline is linear in the samples: up to ``MAX_MAPPED_SAMPLES`` its map
   (``(Tf, Ts)``, built through a ``Ts x Ts`` identity) joins the derivative maps below, so the kernel reads the
   given samples in one matrix product; past it the values themselves are resampled on the host (memory linear
   in the poses; the map would be 80 GB at 100,000 poses).
2. **Derivatives**: Savitzky-Golay filters (``scipy.signal.savgol_filter``, window ``smoothing_window_s``,
   order ``smoothing_polyorder``, polynomial fits over the window's ends) give velocity and acceleration;
   jerk is the filtered derivative of the filtered acceleration. A noisy log (AV2 poses jitter by
   centimetres) would make a second difference meaningless: over +-0.05 s a 1 cm error is a 4 m/s2 error.
   They are linear in the fine positions, so they are built once per grid as matrices (``(4, Tk, Tf)``,
   :func:`kinematic_maps`) and applied in the jitted kernel as one matrix product per quantity. A kept row
   reads the fine grid at most two half-windows before it (jerk filters a filtered value), so the fine grid
   starts there (:func:`fine_grid_start`): a logged history of an hour costs what one of a second does.

3. **Heading**: the given one where there is one (resampled, unwrapped); else the direction of travel,
   held below ``standstill_speed_mps`` (a standing car's jitter would otherwise spin it), starting from the
   ego's t0 heading. A travel direction more than 90 degrees off the held heading is the car reversing:
   its heading turns by pi and the step counts as reversing (what a refit path cannot show).
   Speed is ``|v|`` (or the given speed), longitudinal and lateral acceleration are ``a`` along and across
   the heading, longitudinal jerk the jerk along it, curvature ``(v x a) / |v|^3`` (0 below
   ``curvature_min_speed_mps``).
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from drivemrp.sim.geometry import wrap_angle


def _savgol_matrix(count: int, window: int, polyorder: int, deriv: int, dt_s: float) -> np.ndarray:
    """``(count, count)``: the Savitzky-Golay filter of ``deriv`` as a matrix (applied to the identity)."""
    from scipy.signal import savgol_filter

    window = min(window, count if count % 2 else count - 1)
    if window < 3:  # one or two samples: no derivative can be read
        return np.eye(count) if deriv == 0 else np.zeros((count, count))
    order = min(polyorder, window - 1)
    if deriv > order:
        return np.zeros((count, count))
    return savgol_filter(np.eye(count), window, order, deriv=deriv, delta=dt_s, axis=0, mode="interp")


def smoothing_window_steps(dt_s: float, window_s: float) -> int:
    """The Savitzky-Golay window in grid steps: odd, at least 3."""
    return max(3, int(round(window_s / dt_s)) | 1)


def fine_grid_start(first_step: int, dt_s: float, window_s: float) -> int:
    """The first fine-grid step the rows from t0 on read (see the module docstring, 2): two half-windows
    before t0, or ``first_step`` where the given samples start later."""
    return max(first_step, -2 * (smoothing_window_steps(dt_s, window_s) // 2))


def resample_to_grid(source_t: np.ndarray, values: np.ndarray, fine_t: np.ndarray) -> np.ndarray:
    """Values ``(..., Ts)`` at ``source_t`` (Ts,), increasing -> ``(..., Tf)`` at ``fine_t`` within its span: the
    cubic spline through them (two samples: the straight line). Memory and time linear in ``Ts``."""
    from scipy.interpolate import CubicSpline

    source, fine = np.asarray(source_t, np.float64), np.asarray(fine_t, np.float64)
    values = np.asarray(values, np.float64)
    if len(source) >= 3:
        return CubicSpline(source, values, axis=-1, bc_type="not-a-knot")(fine)
    w = (fine - source[0]) / (source[1] - source[0])
    return values[..., :1] * (1 - w) + values[..., 1:2] * w


def _derivative_maps(num_fine: int, dt_s: float, window_s: float, polyorder: int) -> np.ndarray:
    """``(4, Tf, Tf)`` float64: position (the identity), velocity, acceleration and jerk on the fine grid as
    linear maps of the positions there."""
    window = smoothing_window_steps(dt_s, window_s)
    d1, d2 = (_savgol_matrix(num_fine, window, polyorder, k, dt_s) for k in (1, 2))
    return np.stack([np.eye(num_fine), d1, d2, d1 @ d2])


@functools.lru_cache(maxsize=64)
def kinematic_maps(num_fine: int, kept_from: int, dt_s: float, window_s: float, polyorder: int) -> np.ndarray:
    """``(4, num_fine - kept_from, num_fine)`` float32: the derivative maps at the fine rows from ``kept_from``
    on, read on positions already resampled onto the whole (trimmed) fine grid."""
    return _derivative_maps(num_fine, dt_s, window_s, polyorder)[:, kept_from:].astype(np.float32)


MAX_MAPPED_SAMPLES = 1024


@functools.lru_cache(maxsize=64)
def mapped_kinematic_maps(source_t: tuple[float, ...], fine_t: tuple[float, ...], kept_from: int, dt_s: float,
                          window_s: float, polyorder: int) -> tuple[np.ndarray, np.ndarray]:
    """``(4, Tk, Ts)`` float32: the derivative maps composed with the spline's map (built through a ``Ts x Ts``
    identity), read on the given samples directly; and ``(Tk, Ts)`` float64, the spline's map at the kept rows
    (for given headings and speeds). For at most ``MAX_MAPPED_SAMPLES`` samples."""
    resample = resample_to_grid(source_t, np.eye(len(source_t)), fine_t).T                      # (Tf, Ts)
    maps = _derivative_maps(len(fine_t), dt_s, window_s, polyorder) @ resample
    return maps[:, kept_from:].astype(np.float32), resample[kept_from:]


def _apply(maps, values):
    """(K, Tk, Tf) maps on (M, Tf) values -> (K, M, Tk)."""
    return jnp.einsum("kfs,ms->kmf", maps, values)


def _forward_fill(values, mask, initial):
    """Per position along the last axis: ``values`` at the last True of ``mask`` at or before it, else
    ``initial``; by doubling (log2(T) shifted selects, no gathers and no sequential loop)."""
    filled, have = values, mask
    shift = 1
    while shift < mask.shape[-1]:
        pad = [(0, 0)] * (mask.ndim - 1) + [(shift, 0)]
        earlier = jnp.pad(filled[..., :-shift], pad)
        earlier_have = jnp.pad(have[..., :-shift], pad, constant_values=False)
        filled = jnp.where(have, filled, earlier)
        have = have | earlier_have
        shift *= 2
    return jnp.where(have, filled, initial)


def path_heading(vx, vy, speed, *, initial_rad, standstill_speed_mps: float):
    """Heading, its cos and sin, and reversing flags ``(M, Tf)`` from the velocity: see the module docstring (3).

    A car turns its direction of travel by more than 90 degrees only through a standstill (it reverses), so
    each moving sample is compared with the previous moving one (or the initial heading): a flip toggles
    reversing, and reversing is the parity of the flips so far (a cumulative sum, no sequential loop).
    The direction is carried as a unit vector (the velocity over the speed): cos and sin need no
    trigonometry, which XLA would otherwise redo inside every rule's fusion that reads them.
    """
    moving = speed > standstill_speed_mps
    safe_speed = jnp.where(moving, speed, 1.0)
    ux, uy = vx / safe_speed, vy / safe_speed
    initial = jnp.broadcast_to(jnp.asarray(initial_rad, vx.dtype), vx.shape[:1])[:, None]
    # One forward fill serves both: the travel direction of the last moving sample at or before each one;
    # shifted by one it is the previous moving sample's, and the flips' parity is constant between moving
    # samples, so the held heading is that direction turned by pi where the parity is odd.
    held_x = _forward_fill(ux, moving, jnp.cos(initial))
    held_y = _forward_fill(uy, moving, jnp.sin(initial))
    previous_x = jnp.concatenate([jnp.cos(initial), held_x[:, :-1]], axis=1)
    previous_y = jnp.concatenate([jnp.sin(initial), held_y[:, :-1]], axis=1)
    flip = moving & (ux * previous_x + uy * previous_y < 0)        # more than 90 degrees from the previous
    odd = jnp.cumsum(flip, axis=1) % 2 == 1
    cos_h, sin_h = jnp.where(odd, -held_x, held_x), jnp.where(odd, -held_y, held_y)
    return jnp.arctan2(sin_h, cos_h), cos_h, sin_h, moving & odd


def given_kinematics(maps, x_m, y_m, *, heading_rad=None, speed_mps=None, initial_heading_rad=0.0,
                     standstill_speed_mps: float, curvature_min_speed_mps: float) -> dict:
    """Kinematics ``(M, Tk)`` of trajectories resampled onto the fine grid, positions ``(M, Tf)`` (JAX).

    Args:
      maps: (4, Tk, Tf) from :func:`kinematic_maps`.
      heading_rad, speed_mps: (M, Tk) at the kept rows where given (heading unwrapped along each row), else None.
      initial_heading_rad: (M,) or scalar, the heading held until the path first moves.
    Returns dict of (M, Tk): x_m, y_m, heading_rad, cos_heading, sin_heading, speed_mps, accel_lon_mps2,
      accel_lat_mps2, jerk_mps3, jerk_lon_mps3, curvature_per_m, reversing (bool).
    """
    px, vx, ax, jx = _apply(maps, x_m)
    py, vy, ay, jy = _apply(maps, y_m)
    travel_speed = jnp.hypot(vx, vy)
    if heading_rad is not None:
        heading = heading_rad
        cos_h, sin_h = jnp.cos(heading), jnp.sin(heading)
        reversing = (vx * cos_h + vy * sin_h) < -standstill_speed_mps
        heading = wrap_angle(heading, xp=jnp)
    else:
        heading, cos_h, sin_h, reversing = path_heading(vx, vy, travel_speed, initial_rad=initial_heading_rad,
                                                        standstill_speed_mps=standstill_speed_mps)
    accel_lon = ax * cos_h + ay * sin_h
    accel_lat = -ax * sin_h + ay * cos_h
    # A given speed is reported as given; the rules read accelerations from the positions either way, so
    # a speed that disagrees with the path cannot hide what the path does.
    speed = speed_mps if speed_mps is not None else travel_speed
    moving = travel_speed > curvature_min_speed_mps
    safe = jnp.maximum(travel_speed, 1e-6)
    curvature = jnp.where(moving, (vx * ay - vy * ax) / safe ** 3, 0.0)
    jerk_lon = jx * cos_h + jy * sin_h
    return {"x_m": px, "y_m": py, "heading_rad": heading, "cos_heading": cos_h, "sin_heading": sin_h,
            "speed_mps": speed, "accel_lon_mps2": accel_lon, "accel_lat_mps2": accel_lat,
            "jerk_mps3": jnp.hypot(jx, jy), "jerk_lon_mps3": jerk_lon, "curvature_per_m": curvature,
            "reversing": reversing}
