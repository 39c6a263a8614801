"""A forward-looking pinhole camera on the ego, as the scene model stores it.

The procedural generator draws each scene's camera from ranges around nuPlan's CAM_F0; scenes recorded without a
camera (CommonRoad scenarios, Argoverse 2 forecasting scenarios) can be given :func:`standard_front_camera`, the
middle of those ranges, so that their front view is drawn from the map and the road users the same way.
"""

from __future__ import annotations

import numpy as np

from drivemrp.sim.scene.model import Camera

# The middle of the procedural camera's ranges (configs/scenes/procedural.yaml, `camera`).
STANDARD_IMAGE_SIZE_PX = (1920, 1080)
STANDARD_HORIZONTAL_FOV_DEG = 65.0
STANDARD_PITCH_DOWN_DEG = 1.75
STANDARD_MOUNT_X_M = 1.7        # ahead of the rear axle
STANDARD_MOUNT_HEIGHT_M = 1.525


def forward_camera(*, width_px: int, height_px: int, horizontal_fov_rad: float, principal_offset_px: tuple[float, float],
                   pitch_down_rad: float, mount_x_m: float, mount_height_m: float) -> dict[str, np.ndarray]:
    """A camera looking along the ego's x axis, pitched down, on the centre line; no distortion.

    Returns ``intrinsics (3, 3)``, ``distortion (5,)``, ``camera_from_ego (4, 4)`` (ego frame: x forward, y left,
    z up; camera frame: OpenCV's x right, y down, z forward), ``image_size_px (2,)`` as (width, height) and
    ``horizontal_fov_deg``.
    """
    focal = (width_px / 2) / np.tan(horizontal_fov_rad / 2)
    intrinsics = np.array([[focal, 0.0, width_px / 2 + principal_offset_px[0]],
                           [0.0, focal, height_px / 2 + principal_offset_px[1]],
                           [0.0, 0.0, 1.0]])
    # Columns: the camera's x (right), y (down), z (forward) axes in the ego frame, before pitch.
    level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    # Pitching down rotates about the ego's +y axis (a positive angle tips the forward axis to -z).
    pitch_rotation = np.array([[np.cos(pitch_down_rad), 0.0, np.sin(pitch_down_rad)], [0.0, 1.0, 0.0],
                               [-np.sin(pitch_down_rad), 0.0, np.cos(pitch_down_rad)]])
    ego_from_camera_rotation = pitch_rotation @ level
    position = np.array([mount_x_m, 0.0, mount_height_m])
    camera_from_ego = np.eye(4)
    camera_from_ego[:3, :3] = ego_from_camera_rotation.T
    camera_from_ego[:3, 3] = -ego_from_camera_rotation.T @ position
    return {"intrinsics": intrinsics, "distortion": np.zeros(5), "camera_from_ego": camera_from_ego,
            "image_size_px": np.array([width_px, height_px]),
            "horizontal_fov_deg": float(np.rad2deg(horizontal_fov_rad))}


def standard_front_camera() -> Camera:
    """The standard front camera as a scene's :class:`Camera` (present)."""
    width, height = STANDARD_IMAGE_SIZE_PX
    model = forward_camera(width_px=width, height_px=height,
                           horizontal_fov_rad=float(np.deg2rad(STANDARD_HORIZONTAL_FOV_DEG)),
                           principal_offset_px=(0.0, 0.0), pitch_down_rad=float(np.deg2rad(STANDARD_PITCH_DOWN_DEG)),
                           mount_x_m=STANDARD_MOUNT_X_M, mount_height_m=STANDARD_MOUNT_HEIGHT_M)
    return Camera(intrinsics=model["intrinsics"].astype(np.float32), distortion=model["distortion"].astype(np.float32),
                  camera_from_ego=model["camera_from_ego"].astype(np.float32),
                  image_size_px=model["image_size_px"].astype(np.int32), present=np.asarray(True))
