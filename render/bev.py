"""The BEV layout (OpenCV): map, agents, ego and the planned trajectory with its speed as colour.

Heading-up, x (forward) pointing up and y (left) pointing left. With
``framing: fit`` (the default) each scene's frame is fitted to what it shows:
the scale and the ego's place are chosen so that every path drawn for the
scene, the ego and the lanes beside it fill the picture and no path leaves it
(a scale bar says the scale); ``fixed`` puts the rear axle at the centre
column, ``ego_row_fraction`` down, at ``metres_per_pixel``.

Colours come from :mod:`drivemrp.render.palette`: nothing but the trajectory
lies on the speed scale. Lines are told apart by stroke: dashed (painted
dashes along the line's arc length), solid, double solid (two strokes), road
edge (thick, lighter), stop line (a thick bar). Road users are filled
oriented boxes coloured by type with a heading mark, their track id, a
velocity arrow and their past (the track of their centre and outlines at
whole seconds back, from t0 and before only: nobody knows their future); their
boxes go back over the path (:class:`RoadUserLayer`), so a path runs under the
road user it meets. The ego box is drawn again over the start of the path. Where the plan closes in on a
road user that keeps its t0 velocity, both bodies at the moment of closest approach are drawn translucent,
with a white ring where they touch (:func:`draw_closest_approaches`, :mod:`drivemrp.render.closest_approach`).
Everything is anti-aliased at sub-pixel precision and deterministic (same
input, same bytes).

A scene's layout is drawn once (:func:`render_bev_base`) and each sample
draws only its trajectory over a copy (:func:`draw_trajectory_bev`).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from drivemrp.render import palette
from drivemrp.render.closest_approach import RoadUserForecast, closest_approaches, contact_point_m, ego_body_boxes
from drivemrp.render.render_config import BevConfig
from drivemrp.render.speed_colours import draw_speed_legend, speed_colours_bgr
from drivemrp.sim.geometry import box_corners
from drivemrp.sim.scene.model import AgentType, LineType, Scene, drivable_rings

_SHIFT = 4  # fixed-point fractional bits for cv2 drawing
_SCALE = 1 << _SHIFT
BACKGROUND, DRIVABLE, CROSSWALK = palette.BACKGROUND, palette.DRIVABLE, palette.CROSSWALK
WHITE, ROAD_EDGE, STOP_LINE, EGO = palette.LANE_LINE, palette.ROAD_EDGE, palette.STOP_LINE, palette.EGO
AGENT_COLOURS = {AgentType.VEHICLE: palette.VEHICLE, AgentType.PEDESTRIAN: palette.PEDESTRIAN,
                 AgentType.BICYCLE: palette.BICYCLE, AgentType.STATIC_OBJECT: palette.STATIC_OBJECT,
                 AgentType.UNSET: palette.UNSET_AGENT}


def road_user_colour(agent_type) -> tuple[int, int, int]:
    """The BGR colour a road user of ``agent_type`` (an :class:`AgentType` value) is drawn in."""
    return AGENT_COLOURS.get(int(agent_type), palette.UNSET_AGENT)   # an IntEnum key matches its int


def road_user_forecast(scene: Scene) -> RoadUserForecast:
    """The scene's road users at t0 for the closest-approach marks, in their BEV colours."""
    return RoadUserForecast.of(scene, road_user_colour)


@dataclasses.dataclass(frozen=True)
class BevFrame:
    """Where the ego-frame origin (the rear axle at t0) sits in the picture, and the scale."""

    metres_per_pixel: float
    ego_col: float
    ego_row: float

    def to_json(self) -> dict:
        return {"metres_per_pixel": round(self.metres_per_pixel, 5),
                "ego_px": [round(self.ego_col, 2), round(self.ego_row, 2)]}


def fixed_frame(config: BevConfig) -> BevFrame:
    return BevFrame(config.metres_per_pixel, config.width_px / 2.0, config.height_px * config.ego_row_fraction)


def fit_frame(config: BevConfig, paths_xy_m: list[np.ndarray], *, ego_length_m: float, ego_width_m: float,
              rear_axle_to_center_m: float) -> BevFrame:
    """The frame that holds every path ``(F, 2)``, the ego and its footprint at each path's end, with
    ``fit_margin_m`` around, at least ``fit_min_half_width_m`` to each side and ``fit_min_length_m`` along; the
    scale is clipped to ``fit_metres_per_pixel`` (a path longer than the coarsest scale shows could leave it)."""
    if config.framing == "fixed":
        return fixed_frame(config)
    reach = np.hypot(ego_length_m / 2 + rear_axle_to_center_m, ego_width_m / 2)   # rear axle -> farthest corner
    points = np.vstack([np.zeros((1, 2))] + [np.asarray(p, np.float64).reshape(-1, 2) for p in paths_xy_m])
    x0, x1 = points[:, 0].min() - reach - config.fit_margin_m, points[:, 0].max() + reach + config.fit_margin_m
    y0, y1 = points[:, 1].min() - reach - config.fit_margin_m, points[:, 1].max() + reach + config.fit_margin_m
    y0, y1 = min(y0, -config.fit_min_half_width_m), max(y1, config.fit_min_half_width_m)
    if x1 - x0 < config.fit_min_length_m:          # short paths: the extra room goes ahead of the ego
        x1 = x0 + config.fit_min_length_m
    low, high = config.fit_metres_per_pixel
    mpp = float(np.clip(max((x1 - x0) / config.height_px, (y1 - y0) / config.width_px), low, high))
    return BevFrame(mpp, config.width_px / 2.0 + (y0 + y1) / (2 * mpp), config.height_px / 2.0 + (x0 + x1) / (2 * mpp))


class BevCanvas:
    """Ego-frame metres -> pixel coordinates of a BEV image (``frame``: default the fixed one)."""

    def __init__(self, config: BevConfig, frame: BevFrame | None = None):
        frame = frame or fixed_frame(config)
        self.config = config
        self.frame = frame
        self.mpp = frame.metres_per_pixel
        self.centre_col = frame.ego_col
        self.ego_row = frame.ego_row

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """Float pixel (col, row) ``(..., 2)`` of ego-frame points ``(..., 2)``."""
        xy_m = np.asarray(xy_m, np.float64)
        px = np.empty(xy_m.shape)
        np.subtract(self.centre_col, xy_m[..., 1] / self.mpp, out=px[..., 0])
        np.subtract(self.ego_row, xy_m[..., 0] / self.mpp, out=px[..., 1])
        return px

    def to_fixed(self, xy_m: np.ndarray) -> np.ndarray:
        """Fixed-point int32 pixel coordinates for cv2 drawing with ``shift=_SHIFT``."""
        px = self.to_px(xy_m)
        np.minimum(px, 1e5, out=px)                   # np.clip, without its wrappers (25 calls per BEV)
        np.maximum(px, -1e5, out=px)
        px *= _SCALE
        return np.rint(px, out=px).astype(np.int32)

    def visible_extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the ego frame that the image shows."""
        c = self.config
        return ((self.ego_row - c.height_px) * self.mpp, self.ego_row * self.mpp,
                (self.centre_col - c.width_px) * self.mpp, self.centre_col * self.mpp)


def line_arc_starts(starts: np.ndarray, ends: np.ndarray, line_ids: np.ndarray) -> np.ndarray:
    """Arc length at each segment's start along its polyline (segments of one ``line_id`` in order)."""
    lengths = np.linalg.norm(ends - starts, axis=-1)
    cumulative = np.cumsum(lengths) - lengths
    first_of_line = np.r_[True, line_ids[1:] != line_ids[:-1]]
    line_offset = np.maximum.accumulate(np.where(first_of_line, cumulative, 0.0))
    return cumulative - line_offset


def dash_pieces(starts: np.ndarray, ends: np.ndarray, arc_start: np.ndarray, paint_m: float,
                gap_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The painted pieces of dashed segments ``(N, 2)``: a dash every ``paint_m + gap_m`` of arc length."""
    period = paint_m + gap_m
    lengths = np.linalg.norm(ends - starts, axis=-1)
    first_period = np.floor(arc_start / period)
    last_period = np.floor((arc_start + lengths) / period)
    counts = (last_period - first_period + 1).astype(np.int64)
    segment = np.repeat(np.arange(len(starts)), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    dash_start = (first_period[segment] + offsets) * period
    lo = np.clip(dash_start - arc_start[segment], 0.0, lengths[segment])
    hi = np.clip(dash_start + paint_m - arc_start[segment], 0.0, lengths[segment])
    keep = hi > lo + 1e-6
    segment, lo, hi = segment[keep], lo[keep], hi[keep]
    direction = (ends - starts)[segment] / np.maximum(lengths[segment], 1e-9)[:, None]
    return starts[segment] + direction * lo[:, None], starts[segment] + direction * hi[:, None]


def _polylines(image, canvas: BevCanvas, starts, ends, colour, thickness) -> None:
    if len(starts):
        pairs = canvas.to_fixed(np.stack([starts, ends], 1))
        cv2.polylines(image, list(pairs), False, colour, thickness, cv2.LINE_AA, _SHIFT)


PAINT_ORDER = (LineType.ROAD_EDGE, LineType.SOLID, LineType.DOUBLE_SOLID, LineType.DASHED, LineType.STOP_LINE)


def painted_lines(scene: Scene, dash_m: tuple[float, float]):
    """Yield ``(line_type, starts (N, 2), ends (N, 2))`` per painted type, dashed lines cut into their dashes."""
    road = scene.road_map
    valid = np.asarray(road.line_valid)
    starts = np.asarray(road.line_start_xy_m, np.float64)[valid]
    ends = np.asarray(road.line_end_xy_m, np.float64)[valid]
    types, ids = np.asarray(road.line_type)[valid], np.asarray(road.line_id)[valid]
    for line_type in PAINT_ORDER:
        mine = types == line_type
        if not mine.any():
            continue
        a, b = starts[mine], ends[mine]
        if line_type == LineType.DASHED:
            a, b = dash_pieces(a, b, line_arc_starts(a, b, ids[mine]), *dash_m)
        yield line_type, a, b


def draw_lines(image: np.ndarray, canvas: BevCanvas, scene: Scene) -> None:
    for line_type, a, b in painted_lines(scene, canvas.config.dash_m):
        if line_type == LineType.DASHED:
            _polylines(image, canvas, a, b, WHITE, 1)
        elif line_type == LineType.SOLID:
            _polylines(image, canvas, a, b, WHITE, 2)
        elif line_type == LineType.DOUBLE_SOLID:
            direction = (b - a) / np.maximum(np.linalg.norm(b - a, axis=-1, keepdims=True), 1e-9)
            normal = np.stack([-direction[:, 1], direction[:, 0]], -1) * max(0.25, 1.2 * canvas.mpp)
            _polylines(image, canvas, a + normal, b + normal, WHITE, 1)
            _polylines(image, canvas, a - normal, b - normal, WHITE, 1)
        elif line_type == LineType.ROAD_EDGE:
            _polylines(image, canvas, a, b, ROAD_EDGE, 3)
        else:
            _polylines(image, canvas, a, b, STOP_LINE, 4)


def crosswalk_stripes(polygon: np.ndarray, stripe_m: float = 0.5, period_m: float = 1.0) -> np.ndarray:
    """Zebra stripes ``(N, 4, 2)`` of a (rectangular) crosswalk polygon ``(V, 2)``, across its long axis."""
    centre = polygon.mean(0)
    edges = np.diff(np.vstack([polygon, polygon[:1]]), axis=0)
    long_axis = edges[np.argmax(np.linalg.norm(edges, axis=-1))]
    long_axis = long_axis / max(np.linalg.norm(long_axis), 1e-9)
    across = np.array([-long_axis[1], long_axis[0]])
    half = np.abs((polygon - centre) @ long_axis).max()
    reach = np.abs((polygon - centre) @ across).max()
    offsets = np.arange(-half, half - stripe_m + 1e-6, period_m)[:, None]
    base = centre + offsets * long_axis
    tip = base + stripe_m * long_axis
    return np.stack([base - reach * across, tip - reach * across, tip + reach * across, base + reach * across], 1)


def _distinct_colours(colours: np.ndarray) -> list[tuple[int, ...]]:
    """The distinct rows of ``colours (N, 3)`` in ascending order (``np.unique(axis=0)``'s order, which sets
    which colour is drawn over which; a fifth of its cost on a handful of rows)."""
    return sorted(set(map(tuple, colours.tolist())))


def _draw_boxes(image, canvas: BevCanvas, x, y, heading, length, width, colours, *, fill=True) -> None:
    """Oriented boxes ``(N,)`` with heading marks; ``colours (N, 3)``; one cv2 call per distinct colour."""
    corners = canvas.to_fixed(box_corners(x, y, heading, length, width))          # (N, 4, 2)
    centres = canvas.to_fixed(np.stack([x, y], -1))
    noses = canvas.to_fixed(np.stack([x + 0.5 * length * np.cos(heading), y + 0.5 * length * np.sin(heading)], -1))
    colours = np.asarray(colours, np.int64).reshape(-1, 3)
    for colour in _distinct_colours(colours):
        mine = np.flatnonzero((colours == colour).all(-1))
        colour = tuple(int(c) for c in colour)
        outline = tuple(int(c * 0.55) for c in colour) if fill else colour
        if fill:
            cv2.fillPoly(image, list(corners[mine]), colour, cv2.LINE_AA, _SHIFT)
        marks = np.stack([centres[mine], noses[mine]], 1)
        cv2.polylines(image, list(corners[mine]) + list(marks), True, outline, 1, cv2.LINE_AA, _SHIFT)


def _draw_box(image, canvas: BevCanvas, x, y, heading, length, width, colour, *, fill=True) -> None:
    """One box, drawn as :func:`_draw_boxes` draws it (the same pixels) without its per-colour batching: the
    ego is drawn three times per BEV, and the batching's set-up cost more than the drawing."""
    corners = canvas.to_fixed(box_corners(x, y, heading, length, width))                  # (4, 2)
    mark = canvas.to_fixed(np.array([[x, y], [x + 0.5 * length * np.cos(heading), y + 0.5 * length * np.sin(heading)]]))
    colour = tuple(int(c) for c in colour)
    outline = tuple(int(c * 0.55) for c in colour) if fill else colour
    if fill:
        cv2.fillPoly(image, [corners], colour, cv2.LINE_AA, _SHIFT)
    cv2.polylines(image, [corners, mark], True, outline, 1, cv2.LINE_AA, _SHIFT)


_BACKGROUNDS: dict = {}


def _draw_agent_motion(image, canvas: BevCanvas, scene: Scene, present: np.ndarray, colours) -> None:
    """Each present road user's past over ``agent_history_s`` (its centre's track and its outline a second
    back) and a velocity arrow ``agent_velocity_arrow_s`` long: what is known at t0, never the future.
    Batched: one cv2 call per colour and kind of mark (a call per agent was a third of the BEV's time)."""
    config, agents, now = canvas.config, scene.agents, scene.current_index
    time_s = np.asarray(scene.time_s, np.float64)
    valid = np.asarray(agents.valid)[present, :now + 1]
    x, y = np.asarray(agents.x_m, np.float64)[present], np.asarray(agents.y_m, np.float64)[present]
    colours = np.asarray(colours, np.int64).reshape(-1, 3)
    tracks, ghosts, arrows = [], np.zeros((0, 4, 2), np.int32), np.zeros((0, 5, 2), np.int32)
    if config.agent_history_s > 0:
        past = time_s[:now + 1] >= -config.agent_history_s - 1e-6
        fixed = canvas.to_fixed(np.stack([x[:, :now + 1], y[:, :now + 1]], -1))        # (P, now + 1, 2)
        tracks = [fixed[k, past & valid[k]] for k in range(len(present))]
        second = np.flatnonzero(np.isclose(time_s[:now + 1], -1.0))
        if len(second):
            k = int(second[0])
            heading = np.asarray(agents.heading_rad, np.float64)[present, k]
            ghosts = canvas.to_fixed(box_corners(x[:, k], y[:, k], heading, np.asarray(agents.length_m)[present],
                                                 np.asarray(agents.width_m)[present]))
            ghosts = np.where(valid[:, k, None, None], ghosts, 0)
    if config.agent_velocity_arrow_s > 0:
        velocity = np.stack([np.asarray(agents.vx_mps, np.float64)[present, now],
                             np.asarray(agents.vy_mps, np.float64)[present, now]], -1)
        base = np.stack([x[:, now], y[:, now]], -1)
        tip = base + velocity * config.agent_velocity_arrow_s
        back = -velocity / np.maximum(np.linalg.norm(velocity, axis=-1, keepdims=True), 1e-9)
        side = np.stack([-back[:, 1], back[:, 0]], -1)
        head = np.minimum(1.2, 0.3 * np.linalg.norm(tip - base, axis=-1, keepdims=True))
        # shaft and two barbs as one open polyline: barb, tip, barb, tip, base
        arrows = canvas.to_fixed(np.stack([tip + head * (back + 0.5 * side), tip, tip + head * (back - 0.5 * side),
                                           tip, base], 1))
        arrows = np.where((np.linalg.norm(velocity, axis=-1) > 0.5)[:, None, None], arrows, 0)
    for colour in _distinct_colours(colours):
        mine = np.flatnonzero((colours == colour).all(-1))
        colour = tuple(int(c) for c in colour)
        for marks, closed in (([tracks[k] for k in mine if len(tracks) and len(tracks[k]) > 1]
                               + [arrows[k] for k in mine if len(arrows) and arrows[k].any()], False),
                              ([ghosts[k] for k in mine if len(ghosts) and ghosts[k].any()], True)):
            if marks:
                cv2.polylines(image, marks, closed, colour, 1, cv2.LINE_AA, _SHIFT)


def draw_scale_bar(image: np.ndarray, canvas: BevCanvas) -> None:
    """A bar of a round length (about a fifth of the width) with its length in metres, bottom left."""
    height, width = image.shape[:2]
    target = 0.2 * width * canvas.mpp
    length = max((v for v in (1, 2, 5, 10, 20, 50, 100, 200) if v <= max(target, 1)), default=1)
    pixels = int(round(length / canvas.mpp))
    x0, y0 = 8, height - 10
    cv2.line(image, (x0, y0), (x0 + pixels, y0), palette.TEXT, 2, cv2.LINE_AA)
    for end in (x0, x0 + pixels):
        cv2.line(image, (end, y0 - 4), (end, y0 + 2), palette.TEXT, 1, cv2.LINE_AA)
    cv2.putText(image, f"{length} m", (x0 + pixels + 4, y0 + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, palette.TEXT, 1,
                cv2.LINE_AA)


def draw_type_legend(image: np.ndarray, *, contact_rings: bool = True) -> None:
    """Small swatches naming the road users' and the ego's colours, top right, and the contact ring where the
    BEV draws them."""
    width = image.shape[1]
    if width < 200:
        return
    entries = {name: colour for name, colour in palette.LEGEND.items() if contact_rings or name != "contact"}
    # A backing panel: map lines running under the names would strike them through.
    cv2.rectangle(image, (width - 75, 2), (width - 2, 8 + 12 * len(entries)), palette.BACKGROUND, -1)
    for k, (name, colour) in enumerate(entries.items()):
        y = 10 + 12 * k
        if name == "contact":                                             # drawn as what it names: a ring
            cv2.circle(image, (width - 68, y - 2), 4, colour, 1, cv2.LINE_AA)
        else:
            cv2.rectangle(image, (width - 72, y - 6), (width - 64, y + 2), colour, -1)
        cv2.putText(image, name, (width - 60, y + 2), cv2.FONT_HERSHEY_SIMPLEX, 0.3, palette.TEXT, 1, cv2.LINE_AA)


@dataclasses.dataclass(frozen=True)
class RoadUserLayer:
    """Where a scene's BEV shows road users' t0 boxes and in which colours, to lay them again over a path.

    Why: a path drawn over everything hid the road user it runs into (a car in the ego's lane half under a
    3 px line is a sliver at the sizes a model sees). ``rows``, ``cols`` (M,) pixel indices; ``bgr`` (M, 3)
    the base picture's colours there (box, heading mark and id as drawn)."""

    rows: np.ndarray
    cols: np.ndarray
    bgr: np.ndarray

    @staticmethod
    def of(scene: Scene, config: BevConfig, base: np.ndarray, frame: BevFrame | None = None) -> "RoadUserLayer":
        """The layer of ``scene``'s present road users in ``base`` (its :func:`render_bev_base` picture)."""
        agents, now = scene.agents, scene.current_index
        present = np.flatnonzero(np.asarray(agents.valid)[:, now])
        mask = np.zeros(base.shape[:2], np.uint8)
        if len(present):
            canvas = BevCanvas(config, frame)
            corners = canvas.to_fixed(box_corners(
                np.asarray(agents.x_m, np.float64)[present, now], np.asarray(agents.y_m, np.float64)[present, now],
                np.asarray(agents.heading_rad, np.float64)[present, now],
                np.asarray(agents.length_m, np.float64)[present], np.asarray(agents.width_m, np.float64)[present]))
            cv2.fillPoly(mask, list(corners), 255, cv2.LINE_8, _SHIFT)   # crisp: the box's own pixels only
        rows, cols = np.nonzero(mask)
        return RoadUserLayer(rows, cols, base[rows, cols].copy())

    def draw(self, image: np.ndarray, alpha: float) -> None:
        """Blend the boxes over ``image`` in place at ``alpha`` (1: opaque)."""
        if alpha <= 0 or not len(self.rows):
            return
        under = image[self.rows, self.cols].astype(np.float32)
        image[self.rows, self.cols] = np.rint(alpha * self.bgr + (1.0 - alpha) * under).astype(np.uint8)


def render_bev_base(scene: Scene, config: BevConfig, frame: BevFrame | None = None) -> np.ndarray:
    """The scene's layout without a trajectory: BGR ``(height_px, width_px, 3)`` uint8 (``frame``: see
    :func:`fit_frame`; default the fixed frame)."""
    if scene.batch_shape:
        raise ValueError(f"render_bev_base takes one scene, got batch shape {scene.batch_shape}")
    canvas = BevCanvas(config, frame)
    shape = (config.height_px, config.width_px, 3)
    if shape not in _BACKGROUNDS:
        _BACKGROUNDS[shape] = np.full(shape, BACKGROUND, np.uint8)
    image = _BACKGROUNDS[shape].copy()
    road = scene.road_map
    outer, holes = drivable_rings(road)
    for rings, colour in ((outer, DRIVABLE), (holes, BACKGROUND)):  # holes are cut back out of the road
        if rings:
            cv2.fillPoly(image, [canvas.to_fixed(ring) for ring in rings], colour, cv2.LINE_AA, _SHIFT)
    stripes = [crosswalk_stripes(p[v]) for p, v in zip(np.asarray(road.crosswalk_xy_m, np.float64),
                                                       np.asarray(road.crosswalk_valid)) if v.sum() >= 3]
    if stripes:
        cv2.fillPoly(image, list(canvas.to_fixed(np.concatenate(stripes))), CROSSWALK, cv2.LINE_AA, _SHIFT)
    draw_lines(image, canvas, scene)

    agents, now = scene.agents, scene.current_index
    present = np.flatnonzero(np.asarray(agents.valid)[:, now])
    if len(present):
        colours = [road_user_colour(t) for t in np.asarray(agents.agent_type)[present]]
        _draw_agent_motion(image, canvas, scene, present, colours)
        _draw_boxes(image, canvas, np.asarray(agents.x_m, np.float64)[present, now],
                    np.asarray(agents.y_m, np.float64)[present, now],
                    np.asarray(agents.heading_rad, np.float64)[present, now],
                    np.asarray(agents.length_m, np.float64)[present], np.asarray(agents.width_m, np.float64)[present],
                    colours)
    if config.draw_agent_ids and len(present):
        xy_now = np.stack([np.asarray(agents.x_m)[present, now], np.asarray(agents.y_m)[present, now]], -1)
        pixels = canvas.to_px(xy_now)
        inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < config.width_px) & (pixels[:, 1] >= 0) & \
                 (pixels[:, 1] < config.height_px)
        for (col, row), track_id in zip(pixels[inside], np.asarray(agents.track_id)[present][inside]):
            cv2.putText(image, str(int(track_id)), (int(col) + 4, int(row) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                        (250, 250, 250), 1, cv2.LINE_AA)

    ego = scene.ego
    if config.draw_history:
        valid = np.asarray(ego.valid)
        history = np.stack([np.asarray(ego.x_m)[valid], np.asarray(ego.y_m)[valid]], -1)
        if len(history) > 1:
            cv2.polylines(image, [canvas.to_fixed(history)], False, (150, 150, 150), 1, cv2.LINE_AA, _SHIFT)
    rear_to_centre = float(ego.rear_axle_to_center_m)
    _draw_box(image, canvas, rear_to_centre, 0.0, 0.0, float(ego.length_m), float(ego.width_m), EGO)
    if config.draw_legend:
        draw_speed_legend(image, max_speed_mps=config.max_speed_mps, top_left_px=(8, 18),
                          scale=config.speed_scale)
        draw_type_legend(image, contact_rings=config.closest_approach_within_m > 0
                         and config.closest_approach_contact_ring_px > 0)
    if config.draw_scale_bar:
        draw_scale_bar(image, canvas)
    return image


def draw_footprint_band(image: np.ndarray, canvas: BevCanvas, xy_m: np.ndarray, heading_rad: np.ndarray,
                        colours_bgr: np.ndarray, *, length_m: float, width_m: float, rear_axle_to_center_m: float,
                        alpha: float) -> None:
    """Tint, in place, the area the ego's footprint sweeps through the rear-axle poses ``xy_m (P, 2)`` /
    ``heading_rad (P,)``, each pose's footprint (and, for a long step, the hull joining it to the one before, so
    no gap opens at any speed or step) in its colour ``colours_bgr (P, 3)``, never black, at ``alpha``, and
    outline the area in those colours.

    Why: the path is the rear axle's line, a third of the ego's width; whether the plan meets a road user is
    decided by the body, which reaches half a width to each side and 3-4 m ahead of the axle. With the band a
    contact is the band overlapping a road user's box, seen at the pixel where it happens.
    """
    heading = np.asarray(heading_rad, np.float64)
    centres = np.asarray(xy_m, np.float64) + rear_axle_to_center_m * np.stack([np.cos(heading), np.sin(heading)], -1)
    corners = canvas.to_fixed(box_corners(centres[:, 0], centres[:, 1], heading, length_m, width_m))   # (P, 4, 2)
    height, width = image.shape[:2]
    low = np.maximum(corners.reshape(-1, 2).min(0) // _SCALE - 2, 0)
    high = np.minimum(corners.reshape(-1, 2).max(0) // _SCALE + 3, [width, height])
    if (high <= low).any():
        return                                     # wholly outside the picture
    (x0, y0), (x1, y1) = low, high
    corners = corners - np.array([x0, y0], np.int32) * _SCALE
    region = image[y0:y1, x0:x1]
    # Each footprint, and the hull joining it to the one before where a step is long enough to open a gap
    # between them (fast motion, coarse time steps; at 0.1 s they overlap and a hull would cost a third of
    # the band). One fill per shape: fillPoly given several overlapping polygons fills them even-odd.
    step_m = np.linalg.norm(np.diff(centres, axis=0), axis=-1)
    layer = np.zeros_like(region)                  # speed colours are never black, so black = outside
    colour_list = np.asarray(colours_bgr).tolist()
    for k in range(len(corners)):
        colour = colour_list[k]
        if k and step_m[k - 1] > 0.5 * length_m:
            cv2.fillConvexPoly(layer, cv2.convexHull(np.concatenate([corners[k - 1], corners[k]])), colour,
                               cv2.LINE_8, _SHIFT)
        cv2.fillConvexPoly(layer, corners[k], colour, cv2.LINE_8, _SHIFT)
    inside = layer.any(-1)
    edge = inside & (cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)) == 0)
    blended = cv2.addWeighted(layer, alpha, region, 1.0 - alpha, 0.0)
    region[inside] = blended[inside]
    region[edge] = layer[edge]


def draw_closest_approaches(image: np.ndarray, canvas: BevCanvas, forecast: RoadUserForecast, ego_boxes: np.ndarray,
                            time_s: np.ndarray, rear_axle_xy: np.ndarray, heading_rad: np.ndarray,
                            speed_mps: np.ndarray) -> None:
    """In place: for each road user the plan (the ego's body ``ego_boxes (P, 5)`` at ``time_s (P,)``; its rear
    axle ``rear_axle_xy (P, 2)``, ``heading_rad`` and ``speed_mps (P,)``) passes within
    ``closest_approach_within_m`` at constant velocity, its outline at that moment in its colour, joined by a line
    to its box now, and the ego's outline then in green; a ring where the plan runs into it (see
    :mod:`drivemrp.render.closest_approach`)."""
    config = canvas.config
    for approach in closest_approaches(forecast, ego_boxes, time_s, within_m=config.closest_approach_within_m,
                                       max_road_users=config.closest_approach_max_road_users,
                                       rear_axle_xy=rear_axle_xy, heading_rad=heading_rad, speed_mps=speed_mps):
        colour = tuple(int(c) for c in forecast.colours[approach.road_user])
        now = forecast.box[approach.road_user]
        ends = canvas.to_fixed(np.stack([now[:2], approach.road_user_box[:2]]))
        cv2.line(image, tuple(ends[0]), tuple(ends[1]), colour, 1, cv2.LINE_AA, _SHIFT)
        for box, box_colour in ((approach.road_user_box, colour), (approach.ego_box, EGO)):
            corners = canvas.to_fixed(box_corners(*box))
            if config.closest_approach_fill_alpha > 0:
                _blend_polygon(image, corners, box_colour, config.closest_approach_fill_alpha)
            cv2.polylines(image, [corners], True, box_colour, 2, cv2.LINE_AA, _SHIFT)
        if approach.ego_runs_into and config.closest_approach_contact_ring_px > 0:
            centre = canvas.to_fixed(contact_point_m(approach.ego_box, approach.road_user_box)[None])[0]
            cv2.circle(image, tuple(int(c) for c in centre), config.closest_approach_contact_ring_px * _SCALE,
                       palette.CONTACT, max(2, config.closest_approach_contact_ring_px // 3), cv2.LINE_AA, _SHIFT)


def _blend_polygon(image: np.ndarray, corners_fixed: np.ndarray, colour, alpha: float) -> None:
    """Fill a polygon (fixed-point corners ``(4, 2)``) over ``image`` in place at ``alpha``: translucent, so
    where two such bodies overlap both show (their colours mix)."""
    height, width = image.shape[:2]
    low = np.maximum(corners_fixed.min(0) // _SCALE - 1, 0)
    high = np.minimum(corners_fixed.max(0) // _SCALE + 2, [width, height])
    if (high <= low).any():
        return
    (x0, y0), (x1, y1) = low, high
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(mask, corners_fixed - np.array([x0, y0], np.int32) * _SCALE, 255, cv2.LINE_8, _SHIFT)
    region = image[y0:y1, x0:x1]
    inside = mask > 0
    region[inside] = np.rint((1.0 - alpha) * region[inside] + alpha * np.asarray(colour, np.float32)).astype(np.uint8)


def draw_trajectory_bev(image: np.ndarray, config: BevConfig, x_m: np.ndarray, y_m: np.ndarray,
                        heading_rad: np.ndarray, speed_mps: np.ndarray, *, ego_length_m: float, ego_width_m: float,
                        rear_axle_to_center_m: float, time_s: np.ndarray | None = None,
                        frame: BevFrame | None = None, road_users: RoadUserLayer | None = None,
                        forecast: RoadUserForecast | None = None) -> None:
    """Draw a trajectory ``(F,)`` (rear-axle poses from t0's successor on) in place, coloured by speed.

    The path starts at the ego's rear axle at t0; each piece takes the colour of its mean speed; a dot
    marks every whole second of ``time_s`` (the poses' times after t0; default: a 0.1 s grid) and the ego's
    footprint is outlined at the last pose; the ego box at t0 is drawn again on top of the path's start.
    With ``footprint_band_alpha`` > 0, under the line the area the ego's body sweeps (:func:`draw_footprint_band`).
    ``road_users`` (the scene's :class:`RoadUserLayer`) go back over the path at ``road_users_over_path_alpha``.
    With ``closest_approach_within_m`` > 0 and the scene's ``forecast``, the closest-approach marks
    (:func:`draw_closest_approaches`).
    """
    canvas = BevCanvas(config, frame)
    xy = np.stack([np.r_[0.0, x_m], np.r_[0.0, y_m]], -1)
    speed = np.r_[speed_mps[:1], speed_mps]
    colours = speed_colours_bgr(0.5 * (speed[1:] + speed[:-1]), config.max_speed_mps, config.speed_scale)
    dots = speed_colours_bgr(speed, config.max_speed_mps, config.speed_scale)
    if config.footprint_band_alpha > 0:
        draw_footprint_band(image, canvas, xy, np.r_[0.0, heading_rad], dots, length_m=ego_length_m,
                            width_m=ego_width_m, rear_axle_to_center_m=rear_axle_to_center_m,
                            alpha=config.footprint_band_alpha)
    points = canvas.to_fixed(xy)
    ends, piece_colours = points.tolist(), colours.tolist()       # plain ints: cv2 takes them without conversion
    for k in range(len(points) - 1):
        cv2.line(image, ends[k], ends[k + 1], piece_colours[k], config.trajectory_thickness_px, cv2.LINE_AA, _SHIFT)
    times = np.r_[0.0, time_s] if time_s is not None else 0.1 * np.arange(len(points))
    seconds = np.floor(times + 1e-6)
    for k in np.flatnonzero((seconds[1:] > seconds[:-1]) & (seconds[1:] >= 1)) + 1:  # first pose of each second
        cv2.circle(image, tuple(points[k]), (config.trajectory_thickness_px + 1) * _SCALE,
                   tuple(int(c) for c in dots[k]), -1, cv2.LINE_AA, _SHIFT)
    if road_users is not None:
        road_users.draw(image, config.road_users_over_path_alpha)
    if forecast is not None and config.closest_approach_within_m > 0:
        body = ego_body_boxes(xy[:, 0], xy[:, 1], np.r_[0.0, heading_rad], length_m=ego_length_m, width_m=ego_width_m,
                              rear_axle_to_center_m=rear_axle_to_center_m)
        draw_closest_approaches(image, canvas, forecast, body, times, xy, np.r_[0.0, heading_rad], speed)
    # The ego box at t0 over the path's start (the prompt calls it the green box), then the end footprint.
    _draw_box(image, canvas, rear_axle_to_center_m, 0.0, 0.0, ego_length_m, ego_width_m, EGO)
    last_heading = float(heading_rad[-1])
    centre = xy[-1] + rear_axle_to_center_m * np.array([np.cos(last_heading), np.sin(last_heading)])
    _draw_box(image, canvas, centre[0], centre[1], last_heading, ego_length_m, ego_width_m,
              tuple(int(c) for c in dots[-1]), fill=False)
