"""Frame changes the readers use: points and vectors between a parent frame and a pose, quaternions.

Conventions (the scene format's): x forward, y left, headings counter-clockwise from +x in radians;
quaternions as (w, x, y, z), Hamilton, as nuPlan's ``ego_pose`` / ``lidar`` rows and AV2's
``city_SE3_egovehicle`` store them.
"""

from __future__ import annotations

import numpy as np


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


def quaternion_to_matrix(wxyz) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(wxyz, np.float64) / np.linalg.norm(wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quaternion_yaw(qw, qx, qy, qz, xp=np):
    """Yaw about +z (CCW from +x) of quaternions (w, x, y, z); arrays broadcast."""
    return xp.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
