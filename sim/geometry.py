"""Planar geometry on raw arrays, shared by the scene generator, the rules and the tests.

Functions take an array module ``xp`` (``numpy`` by default, ``jax.numpy`` inside
compiled kernels) so one definition serves both sides. Boxes are 5-DoF:
centre (x, y), heading, length (along the heading) and width.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(angle_rad, xp=np):
    """Wrap angles to [-pi, pi)."""
    return (angle_rad + xp.pi) % (2 * xp.pi) - xp.pi


def rotation_2d(angle_rad, xp=np):
    """Rotation matrices. Shape: (..., 2, 2) for angles (...)."""
    c, s = xp.cos(angle_rad), xp.sin(angle_rad)
    return xp.stack([xp.stack([c, -s], axis=-1), xp.stack([s, c], axis=-1)], axis=-2)


def box_corners(x, y, heading, length, width, xp=np):
    """Corners of oriented boxes, counter-clockwise from front-left.

    Args: arrays broadcastable to a common shape (...).
    Returns: (..., 4, 2).
    """
    return corners_from_cos_sin(x, y, xp.cos(heading), xp.sin(heading), length, width, xp=xp)


def body_boxes(x_m, y_m, heading_rad, *, length_m, width_m, rear_axle_to_center_m) -> np.ndarray:
    """A vehicle's body boxes ``(..., 5)`` (centre x, y, heading, length, width) at rear-axle poses ``(...)``; the
    sizes and the axle-to-centre offset broadcast against the poses (a scalar, or one per row)."""
    heading = np.asarray(heading_rad, np.float64)
    to_centre = np.asarray(rear_axle_to_center_m, np.float64)
    return np.stack([np.asarray(x_m, np.float64) + to_centre * np.cos(heading),
                     np.asarray(y_m, np.float64) + to_centre * np.sin(heading), heading,
                     np.broadcast_to(np.asarray(length_m, np.float64), heading.shape),
                     np.broadcast_to(np.asarray(width_m, np.float64), heading.shape)], -1)


def corners_from_cos_sin(x, y, cos_heading, sin_heading, length, width, xp=np):
    """:func:`box_corners` from the heading's cos and sin (when the caller already has them)."""
    x, y, c, s, length, width = (xp.asarray(v)[..., None] for v in (x, y, cos_heading, sin_heading, length, width))
    # Shape: (4,) local corner signs: front-left, rear-left, rear-right, front-right.
    local_x = length / 2 * xp.asarray([1.0, -1.0, -1.0, 1.0])
    local_y = width / 2 * xp.asarray([1.0, 1.0, -1.0, -1.0])
    corner_x = x + c * local_x - s * local_y
    corner_y = y + s * local_x + c * local_y
    return xp.stack([corner_x, corner_y], axis=-1)


def boxes_overlap(box_a, box_b, margin_m: float = 0.0, xp=np):
    """Separating-axis overlap test of oriented boxes inflated by ``margin_m`` on every side.

    Args:
      box_a, box_b: (..., 5) as (x, y, heading, length, width), broadcastable.
    Returns: bool (...). Strict: boxes that only touch (gap exactly 0) do not overlap.
    """
    corners_a = box_corners(box_a[..., 0], box_a[..., 1], box_a[..., 2],
                            box_a[..., 3] + 2 * margin_m, box_a[..., 4] + 2 * margin_m, xp=xp)
    corners_b = box_corners(box_b[..., 0], box_b[..., 1], box_b[..., 2],
                            box_b[..., 3] + 2 * margin_m, box_b[..., 4] + 2 * margin_m, xp=xp)
    return _separated_on_own_axes(corners_a, corners_b, box_a[..., 2], xp) \
        & _separated_on_own_axes(corners_b, corners_a, box_b[..., 2], xp)


def _separated_on_own_axes(corners_own, corners_other, heading, xp):
    """True where the projections of both boxes overlap on both face normals of ``corners_own``."""
    c, s = xp.cos(heading)[..., None], xp.sin(heading)[..., None]
    overlaps = None
    # The two axes: along the heading (c, s) and across it (-s, c). Shapes: (..., 4) projections.
    for ax, ay in ((c, s), (-s, c)):
        own = corners_own[..., 0] * ax + corners_own[..., 1] * ay
        other = corners_other[..., 0] * ax + corners_other[..., 1] * ay
        low = xp.maximum(own.min(axis=-1), other.min(axis=-1))
        high = xp.minimum(own.max(axis=-1), other.max(axis=-1))
        axis_overlap = high - low > 0
        overlaps = axis_overlap if overlaps is None else overlaps & axis_overlap
    return overlaps






def point_to_box_distance(points_xy, box, xp=np):
    """Euclidean distance from points ``(..., 2)`` to oriented boxes ``(..., 5)`` (0 inside)."""
    dx = points_xy[..., 0] - box[..., 0]
    dy = points_xy[..., 1] - box[..., 1]
    c, s = xp.cos(box[..., 2]), xp.sin(box[..., 2])
    along = xp.abs(c * dx + s * dy) - box[..., 3] / 2
    across = xp.abs(-s * dx + c * dy) - box[..., 4] / 2
    return xp.sqrt(xp.maximum(along, 0.0) ** 2 + xp.maximum(across, 0.0) ** 2)


def box_distance(box_a, box_b, xp=np):
    """Exact Euclidean distance between oriented boxes ``(..., 5)``; 0 where they overlap or touch."""
    distance, _ = box_distance_and_overlap(box_a, box_b, xp=xp)
    return distance


def box_distance_and_overlap(box_a, box_b, xp=np, cos_sin_a=None, cos_sin_b=None):
    """Exact Euclidean distance between oriented boxes ``(..., 5)`` (0 where they overlap), and
    whether they overlap with positive area. ``cos_sin_a/b``: the boxes' heading cos and sin, when the
    caller already has them. See :func:`box_distance_and_overlap_parts` for the method.
    """
    ca, sa = cos_sin_a if cos_sin_a is not None else (xp.cos(box_a[..., 2]), xp.sin(box_a[..., 2]))
    cb, sb = cos_sin_b if cos_sin_b is not None else (xp.cos(box_b[..., 2]), xp.sin(box_b[..., 2]))
    return box_distance_and_overlap_parts((box_a[..., 0], box_a[..., 1], ca, sa, box_a[..., 3] / 2, box_a[..., 4] / 2),
                                          (box_b[..., 0], box_b[..., 1], cb, sb, box_b[..., 3] / 2, box_b[..., 4] / 2),
                                          xp=xp)


def box_distance_and_overlap_parts(parts_a, parts_b, xp=np):
    """:func:`box_distance_and_overlap` on boxes given as separate arrays
    ``(x, y, cos heading, sin heading, half length, half width)``, each broadcastable (...).

    Between disjoint convex polygons the closest pair always includes a vertex
    of one of them, so the distance is the least of the 8 vertex-to-box
    distances, each taken in the other box's frame. Overlap is the
    separating-axis test written with projected half-extents (strict: touching
    boxes do not overlap). Separate arrays rather than a trailing axis of 5 keep
    the long axes innermost, where the compiler vectorises (this is the hot loop
    of the collision rule).
    """
    xa, ya, ca, sa, hla, hwa = parts_a
    xb, yb, cb, sb, hlb, hwb = parts_b
    dx, dy = xb - xa, yb - ya
    cr, sr = ca * cb + sa * sb, ca * sb - sa * cb          # cos, sin of (heading_b - heading_a)
    bx, by = ca * dx + sa * dy, -sa * dx + ca * dy         # b's centre in a's frame
    ax, ay = -(cb * dx + sb * dy), sb * dx - cb * dy       # a's centre in b's frame
    acr, asr = xp.abs(cr), xp.abs(sr)
    overlap = ((xp.abs(bx) < hla + acr * hlb + asr * hwb) & (xp.abs(by) < hwa + asr * hlb + acr * hwb)
               & (xp.abs(ax) < hlb + acr * hla + asr * hwa) & (xp.abs(ay) < hwb + asr * hla + acr * hwa))

    def corner_distances(cx, cy, c, s, hl, hw, other_hl, other_hw):
        """Least distance from the 4 corners of a box (centre cx, cy; axes (c, s) in the other's frame)."""
        ex, ey, fx, fy = c * hl, s * hl, -s * hw, c * hw
        best = None
        for sign_l, sign_w in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            px = cx + sign_l * ex + sign_w * fx
            py = cy + sign_l * ey + sign_w * fy
            dist_sq = xp.maximum(xp.abs(px) - other_hl, 0.0) ** 2 + xp.maximum(xp.abs(py) - other_hw, 0.0) ** 2
            best = dist_sq if best is None else xp.minimum(best, dist_sq)
        return best

    b_in_a = corner_distances(bx, by, cr, sr, hlb, hwb, hla, hwa)
    a_in_b = corner_distances(ax, ay, cr, -sr, hla, hwa, hlb, hwb)
    return xp.where(overlap, 0.0, xp.sqrt(xp.minimum(b_in_a, a_in_b))), overlap


def segments_cross(p0, p1, q0, q1, xp=np):
    """Whether segments p0->p1 and q0->q1 (each ``(..., 2)``) properly cross.

    Strict: the endpoints of each lie strictly on opposite sides of the other, so touching or
    ending on a line is not a crossing.
    """
    def cross(o, a, b):
        return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])

    side_p0, side_p1 = cross(q0, q1, p0), cross(q0, q1, p1)
    side_q0, side_q1 = cross(p0, p1, q0), cross(p0, p1, q1)
    return (side_p0 * side_p1 < 0) & (side_q0 * side_q1 < 0)
