"""The BEV drawn with matplotlib: the baseline of ``drivemrp bench render`` (never used for datasets).

Same content as :mod:`drivemrp.render.bev` (drivable area, crosswalks, lines by
type, agents, ego, the speed-coloured trajectory) at the same size, rendered
with the Agg backend to an array, the way plotting-based pipelines draw BEVs.
"""

from __future__ import annotations

import numpy as np

from drivemrp.render import palette
from drivemrp.render.bev import BevCanvas, dash_pieces, line_arc_starts
from drivemrp.render.render_config import BevConfig
from drivemrp.sim.geometry import box_corners
from drivemrp.sim.scene.model import LineType, Scene, drivable_rings


def render_bev_matplotlib(scene: Scene, config: BevConfig, x_m, y_m, speed_mps, heading_rad=None) -> np.ndarray:
    """RGB ``(height_px, width_px, 3)`` uint8; with ``heading_rad`` (the poses' headings) and
    ``closest_approach_within_m`` > 0 the closest-approach marks as the OpenCV BEV draws them."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure

    canvas = BevCanvas(config)
    dpi = 100
    figure = Figure(figsize=(config.width_px / dpi, config.height_px / dpi), dpi=dpi, facecolor=(0.11, 0.11, 0.11))
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_xlim(0, config.width_px)
    axes.set_ylim(config.height_px, 0)
    axes.axis("off")
    road = scene.road_map
    outer, holes = drivable_rings(road)
    axes.add_collection(PolyCollection([canvas.to_px(r) for r in outer], facecolors=(0.32, 0.32, 0.32),
                                       edgecolors="none"))
    axes.add_collection(PolyCollection([canvas.to_px(r) for r in holes], facecolors=(0.11, 0.11, 0.11),
                                       edgecolors="none"))
    crosswalks = [canvas.to_px(p[v]) for p, v in zip(np.asarray(road.crosswalk_xy_m), np.asarray(road.crosswalk_valid))
                  if v.sum() >= 3]
    axes.add_collection(PolyCollection(crosswalks, facecolors="none", edgecolors=(0.63, 0.63, 0.63), hatch="|||"))
    valid = np.asarray(road.line_valid)
    starts, ends = np.asarray(road.line_start_xy_m)[valid], np.asarray(road.line_end_xy_m)[valid]
    types, ids = np.asarray(road.line_type)[valid], np.asarray(road.line_id)[valid]
    styles = {LineType.SOLID: ((0.92, 0.92, 0.92), 2), LineType.DOUBLE_SOLID: ((1.0, 0.78, 0.0), 2),
              LineType.ROAD_EDGE: ((0.78, 0.55, 0.24), 3), LineType.STOP_LINE: ((0.9, 0.24, 0.24), 3),
              LineType.DASHED: ((0.92, 0.92, 0.92), 1)}
    for line_type, (colour, width) in styles.items():
        mine = types == line_type
        a, b = starts[mine], ends[mine]
        if line_type == LineType.DASHED and len(a):
            a, b = dash_pieces(a, b, line_arc_starts(a, b, ids[mine]), *config.dash_m)
        if len(a):
            axes.add_collection(LineCollection(np.stack([canvas.to_px(a), canvas.to_px(b)], 1), colors=colour,
                                               linewidths=width))
    agents, now = scene.agents, scene.current_index
    present = np.asarray(agents.valid)[:, now]
    if present.any():
        boxes = box_corners(np.asarray(agents.x_m)[present, now], np.asarray(agents.y_m)[present, now],
                            np.asarray(agents.heading_rad)[present, now], np.asarray(agents.length_m)[present],
                            np.asarray(agents.width_m)[present])
        axes.add_collection(PolyCollection(list(canvas.to_px(boxes)), facecolors=(0.24, 0.63, 0.9),
                                           edgecolors=(0.1, 0.3, 0.5)))
        for i in np.flatnonzero(present):
            col, row = canvas.to_px(np.array([agents.x_m[i, now], agents.y_m[i, now]]))
            axes.text(col + 4, row - 4, str(int(agents.track_id[i])), color="white", fontsize=5)
    ego = scene.ego
    axes.add_collection(PolyCollection([canvas.to_px(box_corners(float(ego.rear_axle_to_center_m), 0.0, 0.0,
                                                                 float(ego.length_m), float(ego.width_m)))],
                                       facecolors=(0.35, 0.86, 0.35)))
    path = canvas.to_px(np.stack([np.r_[0.0, x_m], np.r_[0.0, y_m]], -1))
    speed = np.r_[speed_mps[:1], speed_mps]
    trajectory = LineCollection(np.stack([path[:-1], path[1:]], 1), cmap="turbo", linewidths=3)
    trajectory.set_array(0.5 * (speed[1:] + speed[:-1]))
    trajectory.set_clim(0, config.max_speed_mps)
    axes.add_collection(trajectory)
    if heading_rad is not None and config.closest_approach_within_m > 0:
        _closest_approach_marks(axes, canvas, scene, config, x_m, y_m, heading_rad, speed_mps)
    figure.colorbar(trajectory, cax=figure.add_axes((0.02, 0.7, 0.03, 0.25)))
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    agg = FigureCanvasAgg(figure)
    agg.draw()
    return np.asarray(agg.buffer_rgba())[..., :3].copy()


def _rgb(bgr) -> tuple[float, float, float]:
    """A palette colour (BGR, 0-255) as matplotlib's RGB fractions."""
    return tuple(float(c) / 255.0 for c in bgr[::-1])


def _closest_approach_marks(axes, canvas: BevCanvas, scene: Scene, config: BevConfig, x_m, y_m, heading_rad,
                            speed_mps) -> None:
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Circle

    from drivemrp.render.bev import road_user_forecast
    from drivemrp.render.closest_approach import closest_approaches, contact_point_m, ego_body_boxes

    ego = scene.ego
    forecast = road_user_forecast(scene)
    body = ego_body_boxes(np.r_[0.0, x_m], np.r_[0.0, y_m], np.r_[0.0, heading_rad], length_m=float(ego.length_m),
                          width_m=float(ego.width_m), rear_axle_to_center_m=float(ego.rear_axle_to_center_m))
    approaches = closest_approaches(forecast, body, 0.1 * np.arange(len(body)), within_m=config.closest_approach_within_m,
                                    max_road_users=config.closest_approach_max_road_users,
                                    rear_axle_xy=np.stack([np.r_[0.0, x_m], np.r_[0.0, y_m]], -1),
                                    heading_rad=np.r_[0.0, heading_rad], speed_mps=np.r_[speed_mps[:1], speed_mps])
    if not approaches:
        return
    polygons, colours, links = [], [], []
    for approach in approaches:
        polygons += [canvas.to_px(box_corners(*approach.road_user_box)), canvas.to_px(box_corners(*approach.ego_box))]
        colours += [_rgb(forecast.colours[approach.road_user]), _rgb(palette.EGO)]
        links.append(canvas.to_px(np.stack([forecast.box[approach.road_user, :2], approach.road_user_box[:2]])))
    alpha = config.closest_approach_fill_alpha
    axes.add_collection(PolyCollection(polygons, facecolors=[(*c, alpha) for c in colours], edgecolors=colours,
                                       linewidths=2))
    axes.add_collection(LineCollection(links, colors=colours[::2], linewidths=1))
    radius_px = config.closest_approach_contact_ring_px
    for approach in (a for a in approaches if a.ego_runs_into and radius_px > 0):
        centre = canvas.to_px(contact_point_m(approach.ego_box, approach.road_user_box)[None])[0]
        axes.add_patch(Circle(tuple(centre), radius_px, fill=False, edgecolor="white",
                              linewidth=max(2, radius_px // 3) * 0.72))   # px to points at the figure's 100 dpi
