"""A quick top-down preview of a scene (OpenCV), so a person can see what a scene holds.

Ego-centred, x (forward) pointing up. Drivable area grey, lines by type
(dashed white, solid white, double-solid yellow, road edge thick grey, stop
lines red), crosswalks striped, agents coloured by type with their futures
as thin trails, the ego in green with its history. The full BEV renderer of
the render stage supersedes this for datasets.
"""

from __future__ import annotations

import cv2
import numpy as np

from drivemrp.sim.scene.model import AgentType, LineType, Scene, SceneMeta, drivable_rings

# BGR colours.
_BACKGROUND = (32, 32, 32)
_DRIVABLE = (78, 78, 78)
_CROSSWALK = (150, 150, 150)
_LINE_STYLE = {  # type: (colour, thickness px, dashed, doubled)
    LineType.DASHED: ((235, 235, 235), 1, True, False),
    LineType.SOLID: ((235, 235, 235), 2, False, False),
    LineType.DOUBLE_SOLID: ((0, 200, 255), 1, False, True),
    LineType.ROAD_EDGE: ((190, 190, 190), 3, False, False),
    LineType.STOP_LINE: ((60, 60, 230), 3, False, False),
    LineType.VIRTUAL: ((110, 110, 110), 1, True, False),
}
_AGENT_COLOURS = {AgentType.VEHICLE: (230, 160, 60), AgentType.PEDESTRIAN: (60, 200, 250),
                  AgentType.BICYCLE: (220, 90, 220), AgentType.STATIC_OBJECT: (40, 120, 255),
                  AgentType.UNSET: (180, 180, 180)}
_EGO = (90, 220, 90)


class _Canvas:
    """Maps ego-frame metres to pixels: x forward = up, y left = left."""

    def __init__(self, size_px: int, metres_per_pixel: float, forward_offset_m: float):
        self.size = size_px
        self.mpp = metres_per_pixel
        self.centre = np.array([size_px / 2, size_px / 2 + forward_offset_m / metres_per_pixel])
        self.image = np.full((size_px, size_px, 3), _BACKGROUND, dtype=np.uint8)

    def px(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        col = self.centre[0] - xy[..., 1] / self.mpp
        row = self.centre[1] - xy[..., 0] / self.mpp
        # Fixed-point coordinates (4 fractional bits) for sub-pixel anti-aliased drawing.
        return np.round(np.stack([col, row], axis=-1) * 16).astype(np.int32)


def render_scene_preview(scene: Scene, meta: SceneMeta | None = None, *, size_px: int = 800,
                         metres_per_pixel: float = 0.15, forward_offset_m: float = 20.0) -> np.ndarray:
    """A BGR ``(size_px, size_px, 3)`` uint8 image of one (unbatched) scene."""
    if scene.batch_shape:
        raise ValueError(f"render_scene_preview takes one scene, got batch shape {scene.batch_shape}")
    canvas = _Canvas(size_px, metres_per_pixel, forward_offset_m)
    road = scene.road_map
    shift = 4
    outer, holes = drivable_rings(road)
    for ring, colour in [(r, _DRIVABLE) for r in outer] + [(r, _BACKGROUND) for r in holes]:
        cv2.fillPoly(canvas.image, [canvas.px(ring)], colour, cv2.LINE_AA, shift)
    for polygon, valid in zip(np.asarray(road.crosswalk_xy_m), np.asarray(road.crosswalk_valid)):
        if valid.sum() >= 3:
            _hatch(canvas, polygon[valid])
    _draw_lines(canvas, scene)

    agents = scene.agents
    current = scene.current_index
    valid = np.asarray(agents.valid)
    for i in np.flatnonzero(valid[:, current]):
        colour = _AGENT_COLOURS.get(AgentType(int(agents.agent_type[i])), _AGENT_COLOURS[AgentType.UNSET])
        future = np.stack([agents.x_m[i, current:], agents.y_m[i, current:]], axis=-1)[valid[i, current:]]
        if len(future) > 1:
            cv2.polylines(canvas.image, [canvas.px(future)], False, tuple(c // 2 for c in colour), 1, cv2.LINE_AA,
                          shift)
        _box(canvas, agents.x_m[i, current], agents.y_m[i, current], agents.heading_rad[i, current],
             agents.length_m[i], agents.width_m[i], colour)

    ego = scene.ego
    offset = float(ego.rear_axle_to_center_m)
    history = np.stack([ego.x_m, ego.y_m], axis=-1)[np.asarray(ego.valid)]
    for point in history[:-1]:
        cv2.circle(canvas.image, tuple(int(v) for v in canvas.px(point)), 2 * 16, _EGO, -1, cv2.LINE_AA, shift)
    _box(canvas, offset, 0.0, 0.0, float(ego.length_m), float(ego.width_m), _EGO)

    _legend(canvas, meta, scene)
    return canvas.image


def _draw_lines(canvas: _Canvas, scene: Scene) -> None:
    road = scene.road_map
    starts, ends = np.asarray(road.line_start_xy_m), np.asarray(road.line_end_xy_m)
    types, valid = np.asarray(road.line_type), np.asarray(road.line_valid)
    for start, end, line_type in zip(starts[valid], ends[valid], types[valid]):
        colour, thickness, dashed, doubled = _LINE_STYLE[LineType(int(line_type))]
        if doubled:
            direction = (end - start) / max(np.linalg.norm(end - start), 1e-9)
            normal = np.array([-direction[1], direction[0]]) * 0.15
            for sign in (-1, 1):
                _segment(canvas, start + sign * normal, end + sign * normal, colour, thickness, dashed)
        else:
            _segment(canvas, start, end, colour, thickness, dashed)


def _segment(canvas: _Canvas, start, end, colour, thickness, dashed, dash_m=3.0, gap_m=6.0) -> None:
    if not dashed:
        cv2.line(canvas.image, tuple(canvas.px(start)), tuple(canvas.px(end)), colour, thickness, cv2.LINE_AA, 4)
        return
    length = float(np.linalg.norm(end - start))
    direction = (end - start) / max(length, 1e-9)
    for begin in np.arange(0.0, length, dash_m + gap_m):
        stop = min(begin + dash_m, length)
        cv2.line(canvas.image, tuple(canvas.px(start + direction * begin)), tuple(canvas.px(start + direction * stop)),
                 colour, thickness, cv2.LINE_AA, 4)


def _hatch(canvas: _Canvas, polygon: np.ndarray) -> None:
    mask = np.zeros(canvas.image.shape[:2], dtype=np.uint8)
    cv2.fillPoly(mask, [canvas.px(polygon)], 255, cv2.LINE_AA, 4)
    stripes = np.zeros_like(mask)
    for offset in range(-canvas.size, canvas.size, 8):
        cv2.line(stripes, (offset, 0), (offset + canvas.size, canvas.size), 255, 3)
    canvas.image[(mask > 0) & (stripes > 0)] = _CROSSWALK


def _box(canvas: _Canvas, x, y, heading, length, width, colour) -> None:
    from drivemrp.sim.geometry import box_corners

    corners = box_corners(np.float64(x), np.float64(y), np.float64(heading), np.float64(length), np.float64(width))
    cv2.fillPoly(canvas.image, [canvas.px(corners)], colour, cv2.LINE_AA, 4)
    nose = np.array([x, y]) + 0.5 * length * np.array([np.cos(heading), np.sin(heading)])
    cv2.line(canvas.image, tuple(canvas.px([x, y])), tuple(canvas.px(nose)), (20, 20, 20), 2, cv2.LINE_AA, 4)


def _legend(canvas: _Canvas, meta: SceneMeta | None, scene: Scene) -> None:
    lines = []
    if meta is not None:
        lines.append(meta.scene_id)
        attrs = meta.attributes
        if "road_type" in attrs:
            lines.append(str(attrs["road_type"]))
        if "ego_speed_mps" in attrs:
            lines.append(f"ego {attrs['ego_speed_mps']:.1f} m/s")
    lines.append(f"{canvas.mpp:.2f} m/px, x forward = up")
    for row, text in enumerate(lines):
        cv2.putText(canvas.image, text, (10, 22 + 20 * row), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (240, 240, 240), 1,
                    cv2.LINE_AA)


def render_gallery(items: list[tuple[Scene, SceneMeta]], *, columns: int = 4, tile_px: int = 480) -> np.ndarray:
    """A grid of previews (BGR uint8), ``columns`` wide, in the order given."""
    if not items:
        raise ValueError("render_gallery needs at least one scene")
    tiles = [render_scene_preview(scene, meta, size_px=tile_px, metres_per_pixel=0.2) for scene, meta in items]
    columns = min(columns, len(tiles))
    rows = -(-len(tiles) // columns)
    blank = np.full_like(tiles[0], _BACKGROUND)
    tiles += [blank] * (rows * columns - len(tiles))
    grid = [np.concatenate(tiles[r * columns:(r + 1) * columns], axis=1) for r in range(rows)]
    image = np.concatenate(grid, axis=0)
    # Thin separators so tiles read as separate scenes.
    image[:, ::tile_px] = (200, 200, 200)
    image[::tile_px] = (200, 200, 200)
    return image
