"""The front view: a camera image with the planned trajectory projected into it.

For scenes with a real image (nuPlan CAM_F0) the trajectory is drawn on that
image. Procedural scenes get a synthetic view from the same camera model, so
the picture agrees with the BEV: sky, ground, the drivable area, crosswalks,
lane markings by type (dashed as painted dashes), and agents as shaded 3-D
boxes drawn far to near. The trajectory is a ground ribbon of the ego's width
(or a thick line) in the BEV's speed colours, drawn over the ground and under
the agents, clipped at the near plane and at the frustum (nothing behind the
camera reaches the image).

A scene's view is built once (:class:`FrontViewBase`); each sample draws its
trajectory on a copy (:func:`draw_trajectory_front`).
"""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np

from drivemrp.render import palette
from drivemrp.render.bev import ROAD_EDGE, STOP_LINE, WHITE, crosswalk_stripes, painted_lines, road_user_colour
from drivemrp.render.camera_projection import PinholeCamera, clip_and_project_polygons
from drivemrp.render.render_config import DASH_M, FrontViewConfig
from drivemrp.render.speed_colours import draw_speed_legend, speed_colours_bgr
from drivemrp.sim.geometry import box_corners
from drivemrp.sim.scene.front_camera import standard_front_camera
from drivemrp.sim.scene.model import LineType, Scene, drivable_rings

_SHIFT = 4
_SCALE = 1 << _SHIFT
SKY_TOP, SKY_HORIZON = np.array(palette.SKY_TOP), np.array(palette.SKY_HORIZON)
GROUND, ASPHALT = palette.GROUND, palette.ASPHALT
MARKING, EDGE, STOP = WHITE, ROAD_EDGE, STOP_LINE   # the BEV's paint colours
_LINE_WIDTH_M = 0.15


@dataclasses.dataclass
class FrontViewBase:
    """A scene's front view before the trajectory: the ground layer, and agents as a layer with a mask."""

    camera: PinholeCamera
    ground: np.ndarray                  # (H, W, 3) uint8 BGR
    agents: np.ndarray | None = None    # (H, W, 3) uint8, drawn over the trajectory where ``agents_mask``
    agents_mask: np.ndarray | None = None  # (H, W) uint8, 255 where an agent is
    synthetic: bool = True
    markings: np.ndarray | None = None  # (H, W, 3) lane markings, drawn again over the ribbon where ``markings_mask``
    markings_mask: np.ndarray | None = None


def _fixed(pixels: np.ndarray) -> np.ndarray:
    return np.round(np.clip(pixels, -1e5, 1e5) * _SCALE).astype(np.int32)


def _ground_quads(starts: np.ndarray, ends: np.ndarray, width_m: float, offset_m: float = 0.0) -> np.ndarray:
    """Thin ground rectangles ``(N, 4, 3)`` along segments ``(N, 2)``, shifted ``offset_m`` to the left."""
    direction = ends - starts
    direction = direction / np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-9)
    normal = np.stack([-direction[:, 1], direction[:, 0]], -1)
    a, b = starts + normal * offset_m, ends + normal * offset_m
    half = normal * width_m / 2
    quad = np.stack([a - half, b - half, b + half, a + half], 1)
    return np.concatenate([quad, np.zeros(quad.shape[:2] + (1,))], -1)


def _fill(image, camera, planes, polygons_ego: list[np.ndarray], colour) -> None:
    polygons_cam = [camera.to_camera(p) for p in polygons_ego]
    projected = [_fixed(p) for _, p in clip_and_project_polygons(camera, polygons_cam, planes) if len(p) >= 3]
    if projected:
        cv2.fillPoly(image, projected, colour, cv2.LINE_AA, _SHIFT)


@functools.lru_cache(maxsize=8)
def _sky(height: int, width: int) -> np.ndarray:
    ramp = np.linspace(0.0, 1.0, height)[:, None]
    column = (SKY_TOP * (1 - ramp) + SKY_HORIZON * ramp).astype(np.uint8)
    return np.ascontiguousarray(np.broadcast_to(column[:, None, :], (height, width, 3)))


def _on_ground(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], -1)


def _draw_markings(image, camera, planes, scene: Scene) -> None:
    groups = []   # (ground quads (N, 4, 3), colour): one fill each, in the map's order
    for line_type, a, b in painted_lines(scene, DASH_M):
        if line_type in (LineType.DASHED, LineType.SOLID):
            groups.append((_ground_quads(a, b, _LINE_WIDTH_M), MARKING))
        elif line_type == LineType.DOUBLE_SOLID:
            groups.append((np.concatenate([_ground_quads(a, b, _LINE_WIDTH_M, 0.2),
                                           _ground_quads(a, b, _LINE_WIDTH_M, -0.2)]), MARKING))
        elif line_type == LineType.ROAD_EDGE:
            groups.append((_ground_quads(a, b, 0.3), EDGE))
        else:
            groups.append((_ground_quads(a, b, 0.4), STOP))
    if not groups:
        return
    # Every quad clipped and projected in one call; each line still filled on its own (one fillPoly over
    # several lines would fill where they overlap by parity).
    group_of = np.repeat(np.arange(len(groups)), [len(quads) for quads, _ in groups])
    polygons_cam = list(camera.to_camera(np.concatenate([quads for quads, _ in groups])))
    projected: list[list[np.ndarray]] = [[] for _ in groups]
    for k, pixels in clip_and_project_polygons(camera, polygons_cam, planes):
        if len(pixels) >= 3:
            projected[group_of[k]].append(_fixed(pixels))
    for polygons, (_, colour) in zip(projected, groups):
        if polygons:
            cv2.fillPoly(image, polygons, colour, cv2.LINE_AA, _SHIFT)


_BOX_FACES = np.array([[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [1, 5, 6, 2], [2, 6, 7, 3], [3, 7, 4, 0]])


def _box_corners_3d(x, y, heading, length, width, height) -> np.ndarray:
    """Boxes ``(A,)`` -> corners ``(A, 8, 3)``: the ground rectangle (counter-clockwise) then the roof."""
    footprint = box_corners(x, y, heading, length, width)                                   # (A, 4, 2)
    bottom = np.concatenate([footprint, np.zeros(footprint.shape[:-1] + (1,))], -1)
    top = np.concatenate([footprint, np.broadcast_to(np.asarray(height, np.float64)[:, None, None],
                                                     footprint.shape[:-1] + (1,))], -1)
    return np.concatenate([bottom, top], -2)


# Towards the light, camera frame (y down): from above, a little from the camera's side.
_LIGHT = np.array([0.3, -0.8, -0.5]) / np.linalg.norm([0.3, -0.8, -0.5])


def _visible_faces(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For boxes' camera-frame corners ``(A, 8, 3)``: which faces ``(A, 6)`` face the camera (at the origin), and
    each face's shade ``(A, 6)`` (0.4 in shadow to 1.0 lit)."""
    faces = corners[:, _BOX_FACES]                                                          # (A, 6, 4, 3)
    normal = np.cross(faces[..., 1, :] - faces[..., 0, :], faces[..., 2, :] - faces[..., 0, :])
    norm = np.linalg.norm(normal, axis=-1)
    normal = normal / np.maximum(norm, 1e-300)[..., None]
    middle = faces.mean(-2)                                                                  # (A, 6, 3)
    outward = np.where((np.sum(normal * (middle - corners.mean(1)[:, None]), -1) < 0)[..., None], -normal, normal)
    facing = (norm >= 1e-9) & (np.sum(outward * middle, -1) < 0)
    return facing, 0.4 + 0.6 * np.maximum(0.0, outward @ _LIGHT)


def _draw_agents(camera, planes, scene: Scene, shape) -> tuple[np.ndarray, np.ndarray]:
    """The agents as shaded boxes on a black layer ``(H, W, 3)`` and their coverage mask ``(H, W)`` uint8."""
    layer = np.zeros(shape, np.uint8)
    mask = np.zeros(shape[:2], np.uint8)
    agents, now = scene.agents, scene.current_index
    present = np.flatnonzero(np.asarray(agents.valid)[:, now])
    if not len(present):
        return layer, mask
    heights = np.asarray(agents.height_m, np.float64)[present]
    corners = camera.to_camera(_box_corners_3d(
        np.asarray(agents.x_m, np.float64)[present, now], np.asarray(agents.y_m, np.float64)[present, now],
        np.asarray(agents.heading_rad, np.float64)[present, now], np.asarray(agents.length_m, np.float64)[present],
        np.asarray(agents.width_m, np.float64)[present], np.where(heights > 0, heights, 1.5)))     # (A, 8, 3)
    # A box wholly outside one plane of the view (behind the camera, off to a side) is skipped before the
    # shading work: clipping would cull each of its faces anyway (same pixels).
    inside = ~((corners @ planes[:, :3].T + planes[:, 3]) < 0).all(1).any(1)
    corners, present = corners[inside], present[inside]
    order = np.argsort(-np.linalg.norm(corners.mean(1), axis=-1), kind="stable")             # painter's: far first
    corners, present = corners[order], present[order]
    facing, shade = _visible_faces(corners)
    box_of_face, face_of_box = np.nonzero(facing)                                            # far box first
    polygons = list(corners[:, _BOX_FACES][box_of_face, face_of_box])
    base_colours = np.array([road_user_colour(t) for t in np.asarray(agents.agent_type)[present]],
                            np.float64).reshape(-1, 3)
    for k, pixels in clip_and_project_polygons(camera, polygons, planes):
        if len(pixels) >= 3:
            b, f = box_of_face[k], face_of_box[k]
            poly = _fixed(pixels)
            colour = tuple(int(c) for c in np.clip(base_colours[b] * shade[b, f], 0, 255))
            cv2.fillPoly(layer, [poly], colour, cv2.LINE_AA, _SHIFT)
            cv2.polylines(layer, [poly], True, tuple(int(c * 0.5) for c in colour), 1, cv2.LINE_AA, _SHIFT)
            # One polygon a call: fillPoly given several fills their overlaps by parity, not their union.
            cv2.fillPoly(mask, [poly], 255, cv2.LINE_8, _SHIFT)
    return layer, mask


def with_front_camera(scene: Scene, config: FrontViewConfig) -> Scene:
    """``scene`` given :func:`standard_front_camera` where it has no camera and ``config.virtual_camera`` asks for
    one (its front view is then synthesised from the map and the road users, as for procedural scenes)."""
    if bool(np.asarray(scene.camera.present)) or not config.virtual_camera:
        return scene
    return scene.replace(camera=standard_front_camera())


def render_front_base(scene: Scene, config: FrontViewConfig, image: np.ndarray | None = None) -> FrontViewBase:
    """The scene's front view before the trajectory.

    ``image`` (BGR, the camera's full resolution or any size of the same aspect) is drawn on when given;
    otherwise the view is synthesised from the map and the agents. Raises ValueError without a camera.
    """
    if not bool(np.asarray(scene.camera.present)):
        raise ValueError("the scene has no camera")
    camera = PinholeCamera.from_scene_camera(scene.camera).resized(config.width_px)
    shape = (camera.height_px, camera.width_px, 3)
    planes = camera.frustum_planes(config.near_plane_m)
    if image is not None:
        ground = cv2.resize(image, (camera.width_px, camera.height_px), interpolation=cv2.INTER_AREA)
        base = FrontViewBase(camera, ground, synthetic=False)
    else:
        ground = _sky(camera.height_px, camera.width_px).copy()
        far = config.far_m
        _fill(ground, camera, planes, [_on_ground(np.array([[0.0, -far], [far, -far], [far, far], [0.0, far]]))],
              GROUND)
        road = scene.road_map
        outer, holes = drivable_rings(road)
        _fill(ground, camera, planes, [_on_ground(r.astype(np.float64)) for r in outer], ASPHALT)
        _fill(ground, camera, planes, [_on_ground(r.astype(np.float64)) for r in holes], GROUND)
        stripes = [_on_ground(s) for p, v in zip(np.asarray(road.crosswalk_xy_m, np.float64),
                                                 np.asarray(road.crosswalk_valid)) if v.sum() >= 3
                   for s in crosswalk_stripes(p[v])]
        _fill(ground, camera, planes, stripes, MARKING)
        # The markings on a layer of their own too: drawn again over the ribbon, so a crossed line stays visible.
        markings = np.zeros(shape, np.uint8)
        _draw_markings(markings, camera, planes, scene)
        # 255 where any channel is lit (inRange marks the all-black pixels; a reduction over the 3-channel axis
        # was a third of this function's time).
        markings_mask = cv2.bitwise_not(cv2.inRange(markings, (0, 0, 0), (0, 0, 0)))
        cv2.copyTo(markings, markings_mask, ground)
        agents, mask = _draw_agents(camera, planes, scene, shape)
        base = FrontViewBase(camera, ground, agents, mask, markings=markings, markings_mask=markings_mask)
    if config.draw_legend:
        draw_speed_legend(base.ground, max_speed_mps=config.max_speed_mps, top_left_px=(8, 18),
                          scale=config.speed_scale)
    return base


def compose_front_base(base: FrontViewBase) -> np.ndarray:
    """The scene's front view without a trajectory: the ground with the agents over it."""
    out = base.ground.copy()
    if base.agents is not None:
        cv2.copyTo(base.agents, base.agents_mask, out)
    return out


def draw_trajectory_front(base: FrontViewBase, config: FrontViewConfig, x_m: np.ndarray, y_m: np.ndarray,
                          heading_rad: np.ndarray, speed_mps: np.ndarray, *, ego_width_m: float,
                          ego_length_m: float | None = None, rear_axle_to_center_m: float = 0.0) -> np.ndarray:
    """A new image: the base with the trajectory ``(F,)`` (rear-axle poses after t0) projected in.

    With ``ego_length_m`` the ego's footprint at the last pose is drawn too (as in the BEV), so that a short
    plan, e.g. braking to a stop, still shows where the ego ends up beyond the bonnet.
    """
    camera = base.camera
    planes = camera.frustum_planes(config.near_plane_m)
    xy = np.stack([np.r_[0.0, x_m], np.r_[0.0, y_m]], -1).astype(np.float64)
    heading = np.r_[0.0, heading_rad].astype(np.float64)
    speed = np.r_[speed_mps[:1], speed_mps]
    colours = speed_colours_bgr(0.5 * (speed[1:] + speed[:-1]), config.max_speed_mps, config.speed_scale)
    half = ego_width_m / 2 if config.ribbon else 0.25
    normal = np.stack([-np.sin(heading), np.cos(heading)], -1) * half
    left, right = xy + normal, xy - normal
    quads = np.stack([left[:-1], left[1:], right[1:], right[:-1]], 1)                # (F, 4, 2)
    if ego_length_m is not None:
        centre = xy[-1] + rear_axle_to_center_m * np.array([np.cos(heading[-1]), np.sin(heading[-1])])
        footprint = box_corners(centre[0], centre[1], heading[-1], ego_length_m, ego_width_m)
        quads = np.concatenate([quads, footprint[None]])
        colours = np.concatenate([colours, colours[-1:]])
    quads_cam = camera.to_camera(_on_ground(quads))
    overlay = base.ground.copy()
    pieces = [(k, pixels) for k, pixels in clip_and_project_polygons(camera, list(quads_cam), planes)
              if len(pixels) >= 3]
    if pieces:   # fixed point in one call; a fill per piece (each its own colour)
        fixed = np.split(_fixed(np.concatenate([pixels for _, pixels in pieces])),
                         np.cumsum([len(pixels) for _, pixels in pieces])[:-1])
        colour_list = colours.tolist()
        for (k, _), polygon in zip(pieces, fixed):
            cv2.fillPoly(overlay, [polygon], colour_list[k], cv2.LINE_AA, _SHIFT)
    # Outside the ribbon the overlay equals the ground, so one weighted sum over the image blends only the
    # ribbon (its anti-aliased edges were already blended into the overlay by fillPoly).
    out = cv2.addWeighted(overlay, config.ribbon_alpha, base.ground, 1.0 - config.ribbon_alpha, 0.0)
    if base.markings is not None:
        cv2.copyTo(base.markings, base.markings_mask, out)
    if base.agents is not None:
        cv2.copyTo(base.agents, base.agents_mask, out)
    return out
