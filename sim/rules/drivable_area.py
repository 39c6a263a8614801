"""Drivable-area departure: a footprint corner farther than the tolerance from the drivable area.

The distance comes from a per-scene raster (``scene_prep``): the Euclidean
distance from each cell centre to the drivable union (0 inside), read with
bilinear interpolation. Its error is about half a cell (0.1 m at the default
0.2 m); the shapely comparison in the tests holds outside that band. Corners
outside the raster window count as far outside.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from drivemrp.sim.rules.results import DrivableResult

_OUTSIDE_WINDOW_M = 1e3


def distance_outside(raster, points_xy, *, origin_xy: tuple[float, float], resolution_m: float):
    """Bilinear lookup of the raster (HR, WR) at points (..., 2); rows follow y, columns x."""
    height, width = raster.shape
    u = (points_xy[..., 0] - origin_xy[0]) / resolution_m - 0.5
    v = (points_xy[..., 1] - origin_xy[1]) / resolution_m - 0.5
    inside = (u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)
    u0 = jnp.clip(jnp.floor(u), 0, width - 2).astype(jnp.int32)
    v0 = jnp.clip(jnp.floor(v), 0, height - 2).astype(jnp.int32)
    fu = jnp.clip(u - u0, 0.0, 1.0)
    fv = jnp.clip(v - v0, 0.0, 1.0)
    flat = jnp.asarray(raster).reshape(-1)
    index = v0 * width + u0

    def cell(offset):  # indices are clipped above, so the gather may skip its own bounds handling
        return flat.at[index + offset].get(mode="promise_in_bounds")

    top = cell(0) * (1 - fu) + cell(1) * fu
    bottom = cell(width) * (1 - fu) + cell(width + 1) * fu
    value = top * (1 - fv) + bottom * fv
    return jnp.where(inside, value, _OUTSIDE_WINDOW_M)


def check_drivable_area(raster, corners, *, origin_xy, resolution_m: float, tolerance_m: float):
    """Args: raster (HR, WR); corners (N, F, 4, 2). Returns :class:`DrivableResult`: departed, max_departure_m,
    first_departure_step (-1 none), each (N,); and ``step_departure_m`` (N, F), the farthest corner per step."""
    distance = distance_outside(raster, corners, origin_xy=origin_xy, resolution_m=resolution_m).max(-1)  # (N, F)
    over = distance > tolerance_m
    departed = over.any(-1)
    return DrivableResult(departed=departed, max_departure_m=distance.max(-1),
                          first_departure_step=jnp.where(departed, jnp.argmax(over, -1), -1),
                          step_departure_m=distance)


def exact_distance_outside(edges, points_xy):
    """Exact Euclidean distance from points ``(..., 2)`` to the drivable area given by its boundary ``edges``
    ``(E, 4)`` (every ring, exterior and interior; padding far away), 0 inside. Inside is the even-odd rule:
    a ray from the point toward +x crosses an odd number of edges (a vertex on the ray counts once, on the
    edge whose other end lies above). Written without divisions in the (points x edges) loop.

    The loop runs over edges with every point in one vector (a scan carrying the nearest squared distance
    and the crossing parity): XLA on CPU vectorises that along the points, where a (points, E) broadcast
    reduced over its short last axis ran about 40x slower (160 vs 4 ms for 164k points x 64 edges)."""
    x0, y0, x1, y1 = (edges[:, k] for k in range(4))                                    # (E,)
    dx, dy = x1 - x0, y1 - y0
    inverse_length_sq = 1.0 / jnp.maximum(dx * dx + dy * dy, 1e-12)                     # per edge, once
    px, py = points_xy[..., 0], points_xy[..., 1]                                        # (...,)

    def one_edge(carry, edge):
        nearest_sq, inside = carry
        ex0, ey0, ey1, edx, edy, e_inverse_length_sq, e_sign_dy = edge
        rx, ry = px - ex0, py - ey0
        t = jnp.clip((rx * edx + ry * edy) * e_inverse_length_sq, 0.0, 1.0)
        nearest_sq = jnp.minimum(nearest_sq, (rx - t * edx) ** 2 + (ry - t * edy) ** 2)
        # Crossing left of the point, for an edge that straddles its height: the cross product's sign,
        # oriented by the edge's direction in y.
        straddles = (ey0 > py) != (ey1 > py)
        inside = inside ^ (straddles & ((rx * edy - ry * edx) * e_sign_dy < 0))
        return (nearest_sq, inside), None

    start = (jnp.full(px.shape, jnp.inf, px.dtype), jnp.zeros(px.shape, bool))
    (nearest_sq, inside), _ = jax.lax.scan(one_edge, start, (x0, y0, y1, dx, dy, inverse_length_sq, jnp.sign(dy)),
                                           unroll=8)
    return jnp.where(inside, 0.0, jnp.sqrt(nearest_sq))
