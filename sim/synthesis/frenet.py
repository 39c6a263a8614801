"""The ego lane as a Frenet reference line, and the exact mapping of Frenet motion to Cartesian.

A reference path is sampled uniformly every ``step_m`` along its arc length
(so a lookup is an index, not a search): ``xy (R, 2)``, ``heading (R,)``,
``curvature (R,)``, with ``s_i = i * step_m``. Positions are the integral of the
heading, so tangent and position agree. Beyond the last sample the path runs
straight on; curvature is 0 there.

Motion is given in Frenet coordinates as arc length ``s(t)`` and lateral
offset ``d(t)`` (left positive) with their first three time derivatives. The
Cartesian velocity, acceleration and jerk follow analytically, with
``kappa(s)`` piecewise linear (``kappa'`` piecewise constant, ``kappa'' = 0``):

    V = A t + d' n,                 A = s'(1 - kappa d)
    a = (A' - w d') t + (A w + d'') n,            w = kappa s'  (frame turn rate)
    j = (B' - C w) t + (C' + B w) n,  B = A' - w d',  C = A w + d''

where ``t, n`` are the path's unit tangent and normal at ``s``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def build_reference_path(lane_xy: np.ndarray, lane_valid: np.ndarray, *, start_s_m: float, step_m: float,
                         num_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Resample a lane centreline (P, 2) into a uniform reference path starting ``start_s_m`` along it.

    Heading is interpolated linearly between the lane's vertices (vertex heading = mean of the adjacent
    segment headings), curvature is its slope, positions integrate the heading (midpoint rule). Returns
    ``xy (R, 2), heading (R,), curvature (R,), lane_length_m`` (length of the lane itself from the start).
    """
    points = np.asarray(lane_xy, dtype=np.float64)[np.asarray(lane_valid)]
    step = np.diff(points, axis=0)
    seg_len = np.linalg.norm(step, axis=1)
    keep = seg_len > 1e-6
    points = np.concatenate([points[:1], points[1:][keep]])
    step = np.diff(points, axis=0)
    seg_len = np.linalg.norm(step, axis=1)
    seg_heading = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
    vertex_s = np.concatenate([[0.0], np.cumsum(seg_len)])
    if len(seg_heading) > 1:  # end vertices extrapolate the turn of their neighbour
        first, last = 1.5 * seg_heading[0] - 0.5 * seg_heading[1], 1.5 * seg_heading[-1] - 0.5 * seg_heading[-2]
    else:
        first = last = seg_heading[0]
    vertex_heading = np.concatenate([[first], (seg_heading[1:] + seg_heading[:-1]) / 2, [last]])
    s = start_s_m + np.arange(num_points) * step_m
    heading = np.interp(s, vertex_s, vertex_heading)
    slope = np.diff(vertex_heading) / np.maximum(np.diff(vertex_s), 1e-9)
    segment = np.clip(np.searchsorted(vertex_s, s, side="right") - 1, 0, len(slope) - 1)
    curvature = np.where((s >= 0) & (s <= vertex_s[-1]), slope[segment], 0.0)
    start = np.array([np.interp(start_s_m, vertex_s, points[:, 0]), np.interp(start_s_m, vertex_s, points[:, 1])])
    # Midpoint rule: the same formula path_lookup uses inside a cell, so samples and lookups agree.
    middle = (heading[1:] + heading[:-1]) / 2
    xy = start + np.concatenate([[[0.0, 0.0]], np.cumsum(np.stack([np.cos(middle), np.sin(middle)], -1) * step_m,
                                                         axis=0)])
    return xy, heading, curvature, float(vertex_s[-1] - start_s_m)


def project_to_path(path_xy: np.ndarray, path_heading: np.ndarray, step_m: float, points_xy, xp=np):
    """Frenet ``(s, d)`` of points ``(..., 2)`` on a path ``(R, 2)`` (nearest sample, then along its tangent).

    NumPy inputs use a k-d tree for the nearest sample; JAX inputs a dense argmin (jit-able).
    """
    if xp is np:
        from scipy.spatial import cKDTree

        points_xy = np.asarray(points_xy, dtype=np.float64)
        _, nearest = cKDTree(path_xy).query(points_xy.reshape(-1, 2))
        nearest = nearest.reshape(points_xy.shape[:-1])
    else:
        # Shape: (..., R) squared distances to every sample.
        diff = points_xy[..., None, :] - path_xy
        nearest = xp.argmin((diff ** 2).sum(-1), axis=-1)
    base = path_xy[nearest]
    heading = path_heading[nearest]
    offset = points_xy - base
    along = offset[..., 0] * xp.cos(heading) + offset[..., 1] * xp.sin(heading)
    across = -offset[..., 0] * xp.sin(heading) + offset[..., 1] * xp.cos(heading)
    return nearest * step_m + along, across


def path_lookup(path_xy, path_heading, path_curvature, step_m: float, s):
    """Position x and y, heading, curvature and d(curvature)/ds at arc lengths ``s``: five arrays (...), JAX.

    x and y come apart (no trailing axis of 2) so that the long axes stay innermost for the compiler.
    """
    count = path_heading.shape[-1]
    u = s / step_m
    index = jnp.clip(jnp.floor(u), 0, count - 2).astype(jnp.int32)
    frac = u - index
    inside_frac = jnp.clip(frac, 0.0, 1.0)

    def at(array, offset):  # index is clipped to [0, count - 2]: skip the gather's bounds handling
        return jnp.asarray(array).at[index + offset].get(mode="promise_in_bounds")

    h0, h1 = at(path_heading, 0), at(path_heading, 1)
    heading = h0 + (h1 - h0) * inside_frac
    # Inside a cell the heading is linear in s; the midpoint rule integrates it to second order, so the
    # position's derivative agrees with the interpolated heading. Beyond either end: straight on.
    chord = h0 + (h1 - h0) * inside_frac / 2
    along = step_m * frac
    path_x, path_y = jnp.asarray(path_xy)[:, 0], jnp.asarray(path_xy)[:, 1]
    x = at(path_x, 0) + along * jnp.cos(chord)
    y = at(path_y, 0) + along * jnp.sin(chord)
    k0, k1 = at(path_curvature, 0), at(path_curvature, 1)
    inside = (u >= 0) & (u <= count - 1)
    curvature = jnp.where(inside, k0 + (k1 - k0) * inside_frac, 0.0)
    curvature_rate = jnp.where(inside, (k1 - k0) / step_m, 0.0)
    return x, y, heading, curvature, curvature_rate


def frenet_to_cartesian(path_xy, path_heading, path_curvature, step_m: float, s, d):
    """Cartesian kinematics of Frenet motion.

    Args:
      s, d: tuples ``(value, 1st, 2nd, 3rd time derivative)``, each (...).
    Returns a dict of (...) arrays: x_m, y_m, heading_rad, speed_mps, accel_lon_mps2, accel_lat_mps2,
      jerk_lon_mps3 (d accel_lon / dt), jerk_mps3 (magnitude of the jerk vector), curvature_per_m
      (signed, of the driven path), progress_rate_mps (speed along the reference, negative = reversing).
    """
    s0, s1, s2, s3 = s
    d0, d1, d2, d3 = d
    path_x, path_y, theta, kappa, kappa_rate = path_lookup(path_xy, path_heading, path_curvature, step_m, s0)
    kappa_dot = kappa_rate * s1
    kappa_ddot = kappa_rate * s2
    A = s1 * (1 - kappa * d0)
    A1 = s2 * (1 - kappa * d0) - s1 * (kappa_dot * d0 + kappa * d1)
    A2 = (s3 * (1 - kappa * d0) - 2 * s2 * (kappa_dot * d0 + kappa * d1)
          - s1 * (kappa_ddot * d0 + 2 * kappa_dot * d1 + kappa * d2))
    w = kappa * s1
    w1 = kappa_dot * s1 + kappa * s2
    B = A1 - w * d1
    C = A * w + d2
    B1 = A2 - w1 * d1 - w * d2
    C1 = A1 * w + A * w1 + d3
    jerk_t, jerk_n = B1 - C * w, C1 + B * w
    speed = jnp.sqrt(A ** 2 + d1 ** 2)
    safe = jnp.maximum(speed, 1e-6)
    # Unit direction of travel in the (t, n) basis; at standstill, the path direction.
    moving = speed > 1e-3
    ut = jnp.where(moving, A / safe, 1.0)
    un = jnp.where(moving, d1 / safe, 0.0)
    accel_lon = B * ut + C * un
    accel_lat = -B * un + C * ut
    heading = theta + jnp.arctan2(un, ut)
    curvature = jnp.where(moving, (A * C - d1 * B) / safe ** 3, 0.0)
    # d(accel_lon)/dt: the jerk along the direction of travel plus the turn of that direction.
    jerk_lon = jerk_t * ut + jerk_n * un + accel_lat * curvature * speed
    return {"x_m": path_x - d0 * jnp.sin(theta), "y_m": path_y + d0 * jnp.cos(theta),
            "heading_rad": heading, "speed_mps": speed,
            "accel_lon_mps2": accel_lon, "accel_lat_mps2": accel_lat, "jerk_lon_mps3": jerk_lon,
            "jerk_mps3": jnp.sqrt(jerk_t ** 2 + jerk_n ** 2), "curvature_per_m": curvature,
            "progress_rate_mps": A}


def project_near_jax(path_xy, path_heading, path_curvature, step_m: float, points_xy, s_guess, iterations: int = 2):
    """Frenet ``(s, d)`` of points ``(..., 2)`` on a path ``(R, 2)`` in JAX, from a guess of their arc length
    ``s_guess`` (...): Newton steps in the Frenet frame (move to the sample nearest the estimate, add the
    point's offset along that sample's tangent, stretched by ``1 / (1 - curvature x across)``, the arc length
    a tangent offset spans at that lateral offset). Two steps from a guess metres off agree with the
    nearest-sample projection of :func:`project_to_path` to the sample spacing on curves down to a 10 m radius
    with points 6 m off the line (tested), exactly on straight and gently curved stretches. Two lookups per
    point and step, no search over the path.
    """
    count = path_xy.shape[0]
    path_x, path_y = jnp.asarray(path_xy)[:, 0], jnp.asarray(path_xy)[:, 1]
    curvature_all = jnp.asarray(path_curvature)
    # The samples' cos and sin once per path (R,), gathered per point: taken per point, XLA redid the
    # trigonometry inside every fusion that reads s or d (30 of them in the scoring kernel).
    cos_all, sin_all = jnp.cos(jnp.asarray(path_heading)), jnp.sin(jnp.asarray(path_heading))
    x, y = points_xy[..., 0], points_xy[..., 1]

    def at(values, index):
        return values.at[index].get(mode="promise_in_bounds")

    def along_and_across(index):
        cos_h, sin_h = at(cos_all, index), at(sin_all, index)
        dx, dy = x - at(path_x, index), y - at(path_y, index)
        return dx * cos_h + dy * sin_h, -dx * sin_h + dy * cos_h

    nearest = jnp.clip(jnp.round(s_guess / step_m), 0, count - 1).astype(jnp.int32)
    for _ in range(iterations):
        along, across = along_and_across(nearest)
        stretch = 1.0 / jnp.maximum(1.0 - at(curvature_all, nearest) * across, 0.2)
        nearest = jnp.clip(nearest + jnp.round(along * stretch / step_m).astype(jnp.int32), 0, count - 1)
    along, across = along_and_across(nearest)
    return nearest * step_m + along, across
