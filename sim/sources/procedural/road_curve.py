"""Road curves: dense planar curves that roads, lanes and agents are laid along.

A point on a road is given by its arc length ``s`` along the reference line
and its signed lateral offset ``d`` (left positive). Beyond either end the
line continues straight along its end tangent, so agents may drive off the
mapped stretch without jumping.
"""

from __future__ import annotations

import numpy as np


class RoadCurve:
    """A curve sampled densely. Arrays: ``xy (N, 2)``, ``s (N,)``, ``heading (N,)`` (unwrapped), ``curvature (N,)``."""

    def __init__(self, xy: np.ndarray, heading: np.ndarray | None = None, curvature: np.ndarray | None = None):
        xy = np.asarray(xy, dtype=np.float64)
        step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        keep = np.concatenate([[True], step > 1e-9])
        self.xy = xy[keep]
        self.s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.xy, axis=0), axis=1))])
        if heading is None:
            tangent = np.gradient(self.xy, self.s, axis=0)
            heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        else:
            heading = np.asarray(heading, dtype=np.float64)[keep]
        self.heading = heading
        if curvature is None:
            curvature = np.gradient(self.heading, self.s) if len(self.s) > 2 else np.zeros_like(self.s)
        else:
            curvature = np.asarray(curvature, dtype=np.float64)[keep]
        self.curvature = curvature

    @classmethod
    def from_curvature(cls, start_xy, start_heading_rad: float, length_m: float, *,
                       curvature_onset_m: float = 0.0, curvature_per_m: float = 0.0,
                       transition_m: float = 30.0, step_m: float = 0.5) -> "RoadCurve":
        """Straight until ``curvature_onset_m``, then a clothoid over ``transition_m`` into a constant arc.

        Roads are built this way so curvature (and a vehicle's lateral
        acceleration) never jumps. Heading and position are integrated from
        the curvature profile with the trapezoid rule on a fine grid.
        """
        s = np.linspace(0.0, length_m, max(int(np.ceil(length_m / step_m)) + 1, 2))
        ramp = np.clip((s - curvature_onset_m) / transition_m, 0.0, 1.0) if transition_m > 0 \
            else (s >= curvature_onset_m).astype(np.float64)
        curvature = curvature_per_m * ramp
        ds = np.diff(s)
        heading = start_heading_rad + np.concatenate([[0.0], np.cumsum(0.5 * (curvature[1:] + curvature[:-1]) * ds)])
        x = start_xy[0] + np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(heading[1:]) + np.cos(heading[:-1])) * ds)])
        y = start_xy[1] + np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(heading[1:]) + np.sin(heading[:-1])) * ds)])
        return cls(np.stack([x, y], axis=1), heading, curvature)

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def pose(self, s, d=0.0):
        """Points at arc length ``s`` and offset ``d`` (broadcast). Returns ``x, y, heading``, each of s's shape."""
        s = np.asarray(s, dtype=np.float64)
        d = np.asarray(d, dtype=np.float64)
        if d.shape != s.shape:
            d = np.broadcast_to(d, s.shape)
        s_clipped = np.minimum(np.maximum(s, 0.0), self.s[-1])   # np.clip's values, without its wrapper's cost
        x = np.interp(s_clipped, self.s, self.xy[:, 0])
        y = np.interp(s_clipped, self.s, self.xy[:, 1])
        heading = np.interp(s_clipped, self.s, self.heading)
        cos, sin = np.cos(heading), np.sin(heading)
        beyond = s - s_clipped  # negative before the start, positive after the end
        x = x + beyond * cos - d * sin
        y = y + beyond * sin + d * cos
        return x, y, heading

    def points(self, s, d=0.0) -> np.ndarray:
        """``(..., 2)`` points at ``s`` and offset ``d``."""
        x, y, _ = self.pose(s, d)
        return np.stack([x, y], axis=-1)

    def curvature_at(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        inside = (s >= 0) & (s <= self.s[-1])
        return np.where(inside, np.interp(s, self.s, self.curvature), 0.0)

    def curvature_rate_at(self, s) -> np.ndarray:
        """d(curvature)/ds, 1/m^2 (non-zero along clothoid transitions)."""
        s = np.asarray(s, dtype=np.float64)
        rate = np.gradient(self.curvature, self.s) if len(self.s) > 2 else np.zeros_like(self.s)
        inside = (s >= 0) & (s <= self.s[-1])
        return np.where(inside, np.interp(s, self.s, rate), 0.0)

    def sample_s(self, s_from: float, s_to: float, step_m: float) -> np.ndarray:
        """Arc lengths from ``s_from`` to ``s_to`` (inclusive) about ``step_m`` apart."""
        count = max(int(np.ceil(abs(s_to - s_from) / step_m)), 1) + 1
        return np.linspace(s_from, s_to, count)

