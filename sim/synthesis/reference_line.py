"""The ego's reference polyline: its lane, continued through the lanes that follow it, then smoothed.

Real maps cut lanes into short pieces (AV2 lane segments are tens of metres;
nuPlan ends a lane at every lane connector), so the ego's own piece often ends
before the horizon does. Scene files store centrelines without successor links;
a lane continues into another when that one's first point lies within
``join_m`` of its last point and turns by at most ``max_turn_rad`` there
(geometric connectivity, which holds wherever the map's pieces share their end
points, as in both datasets and the procedural scenes). Where several continue
it, the one nearest the end of the ego's logged future is followed while that
point is still ahead of the chain, else the straightest. Behind the ego the
same rule runs on the reversed lanes (the straightest predecessor), so the
line also covers the stretch behind the ego.

Centrelines from real maps carry centimetre noise and kinks where pieces meet;
their heading differences become curvature spikes, and every candidate driven
along the reference inherits them as jerk. A parametric smoothing spline
(``scipy.interpolate.splprep``, residual ``tolerance_m`` per point) removes them
and keeps the line within about that tolerance.
"""

from __future__ import annotations

import numpy as np

from drivemrp.sim.geometry import wrap_angle


def _heading(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def _length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def distance_to_polyline(point: np.ndarray, polyline: np.ndarray) -> float:
    """Euclidean distance from ``point (2,)`` to a polyline ``(P, 2)``."""
    start, end = polyline[:-1], polyline[1:]
    direction = end - start
    t = np.clip(((point - start) * direction).sum(-1) / np.maximum((direction ** 2).sum(-1), 1e-12), 0.0, 1.0)
    return float(np.hypot(*(start + t[:, None] * direction - point).T).min())


def chain_lanes(lanes: list[np.ndarray], first: int, *, join_m: float, max_turn_rad: float, min_length_m: float,
                goal_xy: np.ndarray | None = None, max_joins: int = 32) -> tuple[np.ndarray, list[int]]:
    """Lane ``first`` (points ``(P, 2)`` in driving order) followed by the lanes that continue it.

    Extends until the chain is ``min_length_m`` long or nothing continues it. Returns the chain's points
    and the lane indices used, in order.
    """
    used = [first]
    points = np.asarray(lanes[first], np.float64)
    for _ in range(max_joins):
        if _length(points) >= min_length_m or len(points) < 2:
            break
        end, end_heading = points[-1], _heading(points[-2], points[-1])
        toward_goal = goal_xy is not None and distance_to_polyline(goal_xy, points) > 2.0
        best, best_score = None, None
        for index, lane in enumerate(lanes):
            if index in used or len(lane) < 2 or np.hypot(*(lane[0] - end)) > join_m:
                continue
            turn = abs(float(wrap_angle(_heading(lane[0], lane[1]) - end_heading)))
            if turn > max_turn_rad:
                continue
            # Nearest to the logged end first (to half a metre), then the straightest.
            score = (round(distance_to_polyline(goal_xy, lane) * 2) if toward_goal else 0, turn)
            if best_score is None or score < best_score:
                best, best_score = index, score
        if best is None:
            break
        follow = np.asarray(lanes[best], np.float64)
        points = np.concatenate([points, follow[1:] if np.hypot(*(follow[0] - end)) < 1e-3 else follow])
        used.append(best)
    return points, used


def lane_with_neighbours(lanes: list[np.ndarray], lane: int, *, join_m: float, max_turn_rad: float,
                         ahead_m: float, behind_m: float, goal_xy: np.ndarray | None = None) -> np.ndarray:
    """Lane ``lane`` with its predecessors (at least ``behind_m`` more) and successors (``ahead_m`` in all)."""
    own = np.asarray(lanes[lane], np.float64)
    forward, _ = chain_lanes(lanes, lane, join_m=join_m, max_turn_rad=max_turn_rad, min_length_m=ahead_m,
                             goal_xy=goal_xy)
    backward, _ = chain_lanes([np.asarray(k)[::-1] for k in lanes], lane, join_m=join_m, max_turn_rad=max_turn_rad,
                              min_length_m=_length(own) + behind_m)
    return np.concatenate([backward[len(own):][::-1], forward])


def smooth_polyline(points: np.ndarray, *, tolerance_m: float, spacing_m: float) -> np.ndarray:
    """A smoothing spline through ``points (P, 2)``, resampled every ``spacing_m`` of arc length.

    Lines of fewer than four distinct points (nothing to smooth) come back as they are, deduplicated.
    """
    from scipy.interpolate import splev, splprep

    points = np.asarray(points, np.float64)
    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6]
    points = points[keep]
    if len(points) < 4 or tolerance_m <= 0:
        return points
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    try:
        tck, _ = splprep([points[:, 0], points[:, 1]], u=arc, s=len(points) * tolerance_m ** 2, k=3)
    except (ValueError, TypeError):  # FITPACK refuses degenerate input: keep the line as given
        return points
    samples = np.linspace(0.0, arc[-1], max(int(np.ceil(arc[-1] / spacing_m)) + 1, 2))
    x, y = splev(samples, tck)
    return np.stack([x, y], -1)
