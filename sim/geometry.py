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
    x, y, heading, length, width = (xp.asarray(v)[..., None] for v in (x, y, heading, length, width))
    # Shape: (4,) local corner signs: front-left, rear-left, rear-right, front-right.
    local_x = length / 2 * xp.asarray([1.0, -1.0, -1.0, 1.0])
    local_y = width / 2 * xp.asarray([1.0, 1.0, -1.0, -1.0])
    c, s = xp.cos(heading), xp.sin(heading)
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
    # Shape: (..., 2, 2) the two axes (along heading, across heading).
    axes = xp.stack([xp.stack([xp.cos(heading), xp.sin(heading)], -1),
                     xp.stack([-xp.sin(heading), xp.cos(heading)], -1)], -2)
    # Shape: (..., 4, 2) projections of the 4 corners on the 2 axes.
    proj_own = xp.einsum("...ck,...ak->...ca", corners_own, axes)
    proj_other = xp.einsum("...ck,...ak->...ca", corners_other, axes)
    low = xp.maximum(proj_own.min(axis=-2), proj_other.min(axis=-2))
    high = xp.minimum(proj_own.max(axis=-2), proj_other.max(axis=-2))
    return (high - low > 0).all(axis=-1)


def transform_points(points_xy, origin_xy, origin_heading_rad, xp=np):
    """Express points (..., 2) given in a parent frame in the frame at ``origin`` with ``heading``."""
    c, s = xp.cos(origin_heading_rad), xp.sin(origin_heading_rad)
    dx = points_xy[..., 0] - origin_xy[0]
    dy = points_xy[..., 1] - origin_xy[1]
    return xp.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def rotate_vectors(vectors_xy, angle_rad, xp=np):
    """Rotate vectors (..., 2) by ``angle_rad`` (counter-clockwise)."""
    c, s = xp.cos(angle_rad), xp.sin(angle_rad)
    return xp.stack([c * vectors_xy[..., 0] - s * vectors_xy[..., 1],
                     s * vectors_xy[..., 0] + c * vectors_xy[..., 1]], axis=-1)
