"""Where the plan comes closest to each road user if it keeps its t0 velocity: the BEV's closest-approach marks.

Why: a collision with a moving road user is a matter of timing. The BEV shows the path (its speed as colour,
a dot each second) and each road user's past and velocity arrow; reading contact off that means setting the
path's timing against every arrow, which neither the pixel probe nor the tiny VLM learned (they read contact
with a car in the lane, not with a moving one). These marks put both bodies at the same instant in one place:
for each road user that the plan passes within ``closest_approach_within_m`` (under the constant-velocity
prediction, from what is known at t0 only: never a road user's future), the ego's outline and the road
user's outline at the moment of closest approach, joined to where the road user is now. A contact is two
outlines that touch; a pass that stays clear is two outlines apart. The marks choose road users by the
distance only, so clear passes get them as well as contacts. Where the plan runs into the road user, the BEV
rings the place (:func:`contact_point_m`): at the size a model sees the picture, touching and a metre apart look
alike.

Which contacts are ringed (:attr:`ClosestApproach.ego_runs_into`, :func:`ego_runs_into`): those the plan would
cause, by the tests nuPlan's at-fault metric makes of a contact, in its order (``sim/rules/collision_class.py``):
none for bodies that already overlap at t0 (no plan causes those), none while the ego stands (0.05 m/s or less),
none where the road user comes from behind (its centre more than 150 degrees off the ego's heading, seen from the
rear axle); a ring for a standing road user and for a contact of the ego's front edge; a side contact only where
the ego moves sideways (across its heading at t0) towards the road user faster than the road user moves sideways
towards the ego (nuPlan's test, "the ego is across two lanes", needs lanes the picture does not know). Why: kept at their t0 velocity, the cars
around the ego in real recorded traffic run into it from behind, into its standing body and into its side from
the next lane; half the CommonRoad expert drives were ringed, and the model read the ring as the plan's
collision, which the label never makes of them.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from drivemrp.sim.geometry import body_boxes, box_corners, box_distance, box_distance_and_overlap_parts
from drivemrp.sim.rules.collision_class import BEHIND_ANGLE_RAD, STOPPED_SPEED_MPS

CLOSING_M = 0.5  # a road user is marked only if the plan comes at least this much closer to it than at t0 (or touches it)


@dataclasses.dataclass(frozen=True)
class RoadUserForecast:
    """A scene's present road users at t0, for the constant-velocity prediction.

    ``box (A, 5)`` x, y, heading, length, width (ego frame, m, rad); ``velocity_mps (A, 2)``;
    ``colours (A, 3)`` BGR, as the BEV draws them."""

    box: np.ndarray
    velocity_mps: np.ndarray
    colours: np.ndarray

    @staticmethod
    def of(scene, colour_of_type) -> "RoadUserForecast":
        """``scene``'s road users present at t0; ``colour_of_type``: an agent type -> its BGR colour."""
        agents, now = scene.agents, scene.current_index
        present = np.flatnonzero(np.asarray(agents.valid)[:, now])
        box = np.stack([np.asarray(agents.x_m, np.float64)[present, now],
                        np.asarray(agents.y_m, np.float64)[present, now],
                        np.asarray(agents.heading_rad, np.float64)[present, now],
                        np.asarray(agents.length_m, np.float64)[present],
                        np.asarray(agents.width_m, np.float64)[present]], -1).reshape(-1, 5)
        velocity = np.nan_to_num(np.stack([np.asarray(agents.vx_mps, np.float64)[present, now],
                                           np.asarray(agents.vy_mps, np.float64)[present, now]], -1)).reshape(-1, 2)
        colours = np.array([colour_of_type(t) for t in np.asarray(agents.agent_type)[present]],
                           np.int64).reshape(-1, 3)
        return RoadUserForecast(np.nan_to_num(box), velocity, colours)


@dataclasses.dataclass(frozen=True)
class ClosestApproach:
    """One road user's closest approach: its index in the forecast, the pose index ``k`` and time ``time_s``
    at which it happens, the gap ``gap_m`` (0: the bodies touch), the ego's body box and the road user's box
    then ``(5,)``, and whether the plan runs into it there (``ego_runs_into``)."""

    road_user: int
    k: int
    time_s: float
    gap_m: float
    ego_box: np.ndarray
    road_user_box: np.ndarray
    ego_runs_into: bool = False   # a contact the plan would cause (see the module docstring): the ringed ones


def ego_body_boxes(x_m: np.ndarray, y_m: np.ndarray, heading_rad: np.ndarray, *, length_m: float, width_m: float,
                   rear_axle_to_center_m: float) -> np.ndarray:
    """The ego's body ``(P, 5)`` at rear-axle poses ``(P,)``."""
    return body_boxes(x_m, y_m, heading_rad, length_m=length_m, width_m=width_m,
                      rear_axle_to_center_m=rear_axle_to_center_m)


def ego_runs_into(ego_box: np.ndarray, road_user_box: np.ndarray, road_user_velocity_mps: np.ndarray, *,
                  k: int, gap_m: float, rear_axle_xy: np.ndarray, heading_rad: float, speed_mps: float) -> bool:
    """Whether a contact at pose ``k`` (``gap_m`` <= 0) between the ego's body ``ego_box (5,)`` and the road
    user's ``road_user_box (5,)`` is one the plan causes, in the order of nuPlan's classes (module docstring):
    not at t0 (``k`` 0), not while the ego stands (``speed_mps`` 0.05 or less), not from behind (the road user's
    centre more than 150 degrees off ``heading_rad``, seen from the rear axle ``rear_axle_xy (2,)``); then yes for
    a standing road user (0.05 m/s or less) and for a contact of the ego's front edge; a side contact only where
    the ego moves across its t0 heading (the frame's y axis: the boxes and velocities are in the ego frame at
    t0) towards the road user faster than the road user moves across it towards the ego (nuPlan blames a side
    contact on the ego when it is across two lanes, which the picture cannot know: the ego swerving into a car
    is its doing, a car drifting into the ego is not)."""
    if gap_m > 0.0 or k < 1 or speed_mps <= STOPPED_SPEED_MPS:
        return False
    cos_h, sin_h = np.cos(heading_rad), np.sin(heading_rad)
    to_user = np.asarray(road_user_box[:2], np.float64) - rear_axle_xy
    if abs(np.arctan2(-to_user[0] * sin_h + to_user[1] * cos_h, to_user @ [cos_h, sin_h])) > float(BEHIND_ANGLE_RAD):
        return False
    road_user_speed = float(np.hypot(*road_user_velocity_mps))
    if road_user_speed <= STOPPED_SPEED_MPS:
        return True
    half_length = ego_box[3] / 2
    front = (ego_box[0] + half_length * cos_h, ego_box[1] + half_length * sin_h, cos_h, sin_h, 0.0, ego_box[4] / 2)
    user = (road_user_box[0], road_user_box[1], np.cos(road_user_box[2]), np.sin(road_user_box[2]),
            road_user_box[3] / 2, road_user_box[4] / 2)
    front_gap, front_overlap = box_distance_and_overlap_parts(front, user)
    if front_overlap or front_gap <= 0.0:
        return True
    # Sideways is across the ego's lane at t0, the picture's frame (x along the ego's heading then): both bodies
    # move along it alike, and what closes the gap is the motion across it.
    side = 1.0 if road_user_box[1] >= ego_box[1] else -1.0
    return bool(side * speed_mps * sin_h > -side * float(road_user_velocity_mps[1]))


def closest_approaches(forecast: RoadUserForecast, ego_boxes: np.ndarray, time_s: np.ndarray, *, within_m: float,
                       max_road_users: int, rear_axle_xy: np.ndarray | None = None,
                       heading_rad: np.ndarray | None = None,
                       speed_mps: np.ndarray | None = None) -> list[ClosestApproach]:
    """The road users whose constant-velocity boxes come within ``within_m`` of the ego's ``ego_boxes (P, 5)`` at
    the poses' times ``time_s (P,)`` (s after t0; the first pose is t0), and closer than at t0 by
    :data:`CLOSING_M` (or touching), nearest first, at most ``max_road_users``; for each, the first pose where
    its gap is smallest (to a micron). With the ego's rear-axle poses ``rear_axle_xy (P, 2)``, ``heading_rad
    (P,)`` and ``speed_mps (P,)``, each contact says whether the plan runs into the road user
    (:func:`ego_runs_into`); without them none does."""
    if not len(forecast.box) or not len(ego_boxes):
        return []
    t = np.asarray(time_s, np.float64)
    centres = forecast.box[:, None, :2] + forecast.velocity_mps[:, None, :] * t[None, :, None]   # (A, P, 2)
    # Bounding circles first: a road user whose centre stays farther than both half-diagonals plus
    # ``within_m`` from the ego's at every pose cannot qualify; only the rest get the exact box distance.
    reach = 0.5 * np.hypot(forecast.box[:, 3], forecast.box[:, 4])[:, None] + \
        0.5 * np.hypot(ego_boxes[:, 3], ego_boxes[:, 4])[None, :]                            # (A, P)
    near = np.flatnonzero((np.linalg.norm(centres - ego_boxes[None, :, :2], axis=-1) - reach <= within_m).any(1))
    if not len(near):
        return []
    moved = np.repeat(forecast.box[near, None, :], len(t), axis=1)                   # (N, P, 5)
    moved[..., :2] = centres[near]
    gaps = box_distance(np.broadcast_to(ego_boxes[None], moved.shape), moved)        # (N, P)
    # The first pose within a micron of the smallest gap: passing alongside, the gap is flat to rounding and
    # a bare argmin would pick whichever pose rounding made smallest, not the first.
    nearest_k = np.argmax(gaps <= gaps.min(axis=1, keepdims=True) + 1e-6, axis=1)     # (N,)
    nearest_gap = gaps[np.arange(len(gaps)), nearest_k]
    # A road user the plan does not close in on (one alongside at a steady gap) gets no mark: it would only
    # repeat its box next to the ego's.
    closing = (nearest_gap <= 0.0) | (nearest_gap <= gaps[:, 0] - CLOSING_M)
    chosen = [a for a in np.argsort(nearest_gap, kind="stable")
              if nearest_gap[a] <= within_m and closing[a]][:max_road_users]
    knows_motion = rear_axle_xy is not None and heading_rad is not None and speed_mps is not None
    found = []
    for a in chosen:
        k = int(nearest_k[a])
        runs_into = knows_motion and ego_runs_into(
            ego_boxes[k], moved[a, k], forecast.velocity_mps[near[a]], k=k, gap_m=float(nearest_gap[a]),
            rear_axle_xy=np.asarray(rear_axle_xy[k], np.float64), heading_rad=float(heading_rad[k]),
            speed_mps=float(speed_mps[k]))
        found.append(ClosestApproach(int(near[a]), k, float(t[k]), float(nearest_gap[a]), ego_boxes[k].copy(),
                                     moved[a, k].copy(), runs_into))
    return found


def contact_point_m(ego_box: np.ndarray, road_user_box: np.ndarray) -> np.ndarray:
    """Where two touching boxes ``(5,)`` meet ``(2,)``, m: the centroid of their overlap (OpenCV's convex polygon
    intersection), or, where they only touch (no area), halfway between their centres."""
    ego = box_corners(*ego_box).astype(np.float32)
    other = box_corners(*road_user_box).astype(np.float32)
    area, polygon = cv2.intersectConvexConvex(ego, other)
    if area > 1e-6 and polygon is not None and len(polygon) >= 3:
        moments = cv2.moments(polygon.reshape(-1, 2))
        return np.array([moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]])
    return 0.5 * (np.asarray(ego_box[:2], np.float64) + np.asarray(road_user_box[:2], np.float64))
