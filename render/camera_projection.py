"""Pinhole projection with lens distortion, and clipping to what a camera can see.

Camera frame (OpenCV, as the scene's ``Camera``): x right, y down, z along the
optical axis. Geometry is clipped in camera space before it is projected: at
the near plane (nothing behind the camera ever reaches the image, no
wrap-around) and at the sides of a frustum slightly wider than the image
(``margin``), which keeps the distortion polynomial in the range where it is
monotonic. Projection itself is OpenCV's ``cv2.projectPoints`` with the
camera's (k1, k2, p1, p2, k3).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A camera: intrinsics ``K (3, 3)``, distortion ``(5,)``, ``camera_from_ego (4, 4)``, size (width, height)."""

    intrinsics: np.ndarray
    distortion: np.ndarray
    camera_from_ego: np.ndarray
    width_px: int
    height_px: int

    @classmethod
    def from_scene_camera(cls, camera) -> "PinholeCamera":
        width, height = (int(v) for v in np.asarray(camera.image_size_px))
        return cls(np.asarray(camera.intrinsics, np.float64), np.asarray(camera.distortion, np.float64),
                   np.asarray(camera.camera_from_ego, np.float64), width, height)

    def resized(self, width_px: int) -> "PinholeCamera":
        """The same camera for an image scaled to ``width_px`` (aspect kept)."""
        scale = width_px / self.width_px
        height_px = max(1, int(round(self.height_px * scale)))
        intrinsics = self.intrinsics.copy()
        intrinsics[:2] *= scale
        # Pixel centres: continuous coordinate u maps to (u + 0.5) * scale - 0.5.
        intrinsics[0, 2] = (self.intrinsics[0, 2] + 0.5) * scale - 0.5
        intrinsics[1, 2] = (self.intrinsics[1, 2] + 0.5) * (height_px / self.height_px) - 0.5
        return dataclasses.replace(self, intrinsics=intrinsics, width_px=width_px, height_px=height_px)

    def to_camera(self, points_ego: np.ndarray) -> np.ndarray:
        """Ego-frame points ``(..., 3)`` -> camera-frame points ``(..., 3)``."""
        rotation, translation = self.camera_from_ego[:3, :3], self.camera_from_ego[:3, 3]
        return np.asarray(points_ego, np.float64) @ rotation.T + translation

    def frustum_planes(self, near_m: float, margin: float = 0.25) -> np.ndarray:
        """Half-spaces ``(P, 4)`` as (a, b, c, d) with a x + b y + c z + d >= 0 inside (camera frame).

        The sides pass through the image border widened by ``margin`` of the image size on each side.
        """
        fx, fy, cx, cy = self.intrinsics[0, 0], self.intrinsics[1, 1], self.intrinsics[0, 2], self.intrinsics[1, 2]
        u_min = (-margin * self.width_px - cx) / fx
        u_max = ((1 + margin) * self.width_px - cx) / fx
        v_min = (-margin * self.height_px - cy) / fy
        v_max = ((1 + margin) * self.height_px - cy) / fy
        return np.array([[0.0, 0.0, 1.0, -near_m],
                         [1.0, 0.0, -u_min, 0.0], [-1.0, 0.0, u_max, 0.0],
                         [0.0, 1.0, -v_min, 0.0], [0.0, -1.0, v_max, 0.0]])

    def project_camera_points(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(N, 3)`` (in front of the camera) -> pixels ``(N, 2)``, distortion applied."""
        points_cam = np.asarray(points_cam, np.float64).reshape(-1, 3)
        if not len(points_cam):
            return np.zeros((0, 2))
        if not np.any(self.distortion):
            # Zero distortion: the pinhole division (same result as cv2.projectPoints, without its overhead).
            uvw = points_cam @ self.intrinsics.T
            return uvw[:, :2] / uvw[:, 2:3]
        pixels, _ = cv2.projectPoints(points_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.intrinsics,
                                      self.distortion)
        return pixels.reshape(-1, 2)

    def project_ego_points(self, points_ego: np.ndarray, near_m: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """Ego-frame points ``(N, 3)`` -> pixels ``(N, 2)`` and a mask ``(N,)`` of points beyond the near plane.

        Points behind the near plane get NaN pixels.
        """
        cam = self.to_camera(points_ego).reshape(-1, 3)
        front = cam[:, 2] > near_m
        pixels = np.full((len(cam), 2), np.nan)
        pixels[front] = self.project_camera_points(cam[front])
        return pixels, front


def clip_polygon(points: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of polygon ``(V, 3)`` inside every half-space of ``planes (P, 4)``.

    Works for concave polygons too (the result may carry zero-width bridges, which fill nothing).
    """
    for plane in planes:
        if len(points) == 0:
            break
        side = points @ plane[:3] + plane[3]
        inside = side >= 0
        if inside.all():
            continue
        nxt = np.roll(np.arange(len(points)), -1)
        out = []
        for i in range(len(points)):
            j = nxt[i]
            if inside[i]:
                out.append(points[i])
            if inside[i] != inside[j]:
                t = side[i] / (side[i] - side[j])
                out.append(points[i] + t * (points[j] - points[i]))
        points = np.asarray(out).reshape(-1, 3)
    return points


def clip_and_project_polygons(camera: PinholeCamera, polygons_cam: list[np.ndarray], planes: np.ndarray
                              ) -> list[tuple[int, np.ndarray]]:
    """Clip camera-frame polygons (each ``(V, 3)``) to ``planes`` and project them.

    Returns ``(index, pixels (V', 2))`` for each polygon with something left, in input order. Polygons
    wholly inside are projected in one batch; only those crossing a plane are clipped one by one.
    """
    if not len(polygons_cam):
        return []
    sizes = np.array([len(p) for p in polygons_cam])
    stacked = np.concatenate(polygons_cam)
    vertex_inside = (stacked @ planes[:, :3].T + planes[:, 3]) >= 0       # (sum V, P)
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    # Culled: every vertex outside one same plane. Whole: every vertex inside every plane.
    all_out = np.logical_and.reduceat(~vertex_inside, starts, axis=0).any(1)
    all_in = np.logical_and.reduceat(vertex_inside.all(1), starts)
    result: dict[int, np.ndarray] = {}
    whole = np.flatnonzero(all_in & ~all_out)
    if len(whole):
        pixels = camera.project_camera_points(np.concatenate([polygons_cam[i] for i in whole]))
        for i, part in zip(whole, np.split(pixels, np.cumsum(sizes[whole])[:-1])):
            result[int(i)] = part
    for i in np.flatnonzero(~all_in & ~all_out):
        clipped = clip_polygon(np.asarray(polygons_cam[i]), planes)
        if len(clipped) >= 2:
            result[int(i)] = camera.project_camera_points(clipped)
    return sorted(result.items())
