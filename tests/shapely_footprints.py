"""Oriented boxes built by shapely itself (``box`` placed with ``shapely.affinity``), for references that must
not reuse the project's own ``box_corners``."""

from __future__ import annotations

import numpy as np
import shapely
from shapely import affinity


def footprint(x, y, heading_rad, length_m, width_m) -> shapely.Polygon:
    """One box: centre (x, y), heading, length along the heading and width across it."""
    local = shapely.box(-length_m / 2, -width_m / 2, length_m / 2, width_m / 2)
    return affinity.translate(affinity.rotate(local, float(heading_rad), origin=(0, 0), use_radians=True),
                              float(x), float(y))


def footprints(x, y, heading_rad, length_m, width_m) -> np.ndarray:
    """Boxes for arrays that broadcast to one shape ``(...)``: an object array of polygons of that shape."""
    args = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (x, y, heading_rad, length_m, width_m)))
    flat = [footprint(*values) for values in zip(*(a.ravel() for a in args))]
    return np.array(flat, dtype=object).reshape(args[0].shape)


def footprint_corners(x, y, heading_rad, length_m, width_m) -> np.ndarray:
    """Corners ``(..., 4, 2)`` front-left, rear-left, rear-right, front-right of :func:`footprints`, read from
    shapely's rings by where each corner lies in the box's own frame."""
    polygons = footprints(x, y, heading_rad, length_m, width_m)
    heading = np.broadcast_to(np.asarray(heading_rad, np.float64), polygons.shape)
    out = np.empty(polygons.shape + (4, 2))
    for index in np.ndindex(polygons.shape):
        ring = np.asarray(polygons[index].exterior.coords)[:4]
        centre = ring.mean(0)
        c, s = np.cos(heading[index]), np.sin(heading[index])
        along = (ring - centre) @ np.array([c, s])
        across = (ring - centre) @ np.array([-s, c])
        order = [np.flatnonzero((along > 0) & (across > 0)), np.flatnonzero((along < 0) & (across > 0)),
                 np.flatnonzero((along < 0) & (across < 0)), np.flatnonzero((along > 0) & (across < 0))]
        out[index] = ring[[int(o[0]) for o in order]]
    return out


def illegal_lines_crossed(road_map, corners_xy, start_corners_xy) -> bool:
    """Whether any corner's path (``start_corners_xy`` (4, 2) at t0, then ``corners_xy`` (F, 4, 2)) intersects a
    solid, double-solid or road-edge segment of ``road_map``, by shapely."""
    from drivemrp.sim.scene.model import LineType

    keep = np.asarray(road_map.line_valid) & np.isin(np.asarray(road_map.line_type),
                                                     [LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE])
    if not keep.any():
        return False
    lines = shapely.linestrings(np.stack([road_map.line_start_xy_m[keep], road_map.line_end_xy_m[keep]], 1))
    paths = shapely.linestrings(np.moveaxis(np.concatenate([start_corners_xy[None], corners_xy]), 1, 0))
    return bool(shapely.intersects(paths[:, None], lines[None]).any())
