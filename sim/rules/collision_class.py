"""Collision classes as nuPlan's at-fault metric defines them, and which of them make the ``collision`` label.

nuplan-devkit (``no_ego_at_fault_collisions.py``, ``metrics/utils/collision_utils.py``) classifies each
ego-track contact at its first step, in this order:

1. ``stopped_ego``: the ego's speed is at most 0.05 m/s;
2. ``stopped_track``: the track is a static object or its speed is at most 0.05 m/s;
3. ``active_rear``: the track's centre lies more than 150 degrees off the ego's heading, seen from its rear
   axle (the ego is hit from behind);
4. ``active_front``: the ego's front edge (front-left to front-right corner) touches the track's box;
5. ``active_lateral``: anything else (a side contact).

The ego is at fault for ``stopped_track``, ``active_front`` and an ``active_lateral`` contact while it is
in more than one lane or off the drivable area (a lane change, a cut across). Here "touches" keeps the
collision rule's semantics (within ``collision_margin_m``), and "in more than one lane" is read from the
footprint's corners against the ego's reference lane: each corner's lateral offset, in lane widths from
the reference centreline, names the lane it is in (lanes beside the ego's taken as wide as its own); the
corners disagree, or one is off the drivable area by more than the tolerance. Scene files carry lane
centrelines, not the lane polygons nuPlan tests against, hence this reading.

Which classes the ``collision`` label takes is ``rules.collision_label_classes`` (the names above, with
``active_lateral`` split into ``active_lateral_multi_lane`` and ``active_lateral_in_lane``). The default is
nuPlan's at-fault set: a hard-braking plan rear-ended by a logged follower that cannot react is not a
collision the plan caused; its risk is the braking, which the longitudinal rule labels.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp

from drivemrp.sim.geometry import box_distance_and_overlap_parts
from drivemrp.sim.rules.results import CollisionVerdict
from drivemrp.sim.scene.model import AgentType


class CollisionClass(enum.IntEnum):
    NONE = 0
    STOPPED_EGO = 1
    STOPPED_TRACK = 2
    ACTIVE_REAR = 3
    ACTIVE_FRONT = 4
    ACTIVE_LATERAL_IN_LANE = 5
    ACTIVE_LATERAL_MULTI_LANE = 6


COLLISION_CLASS_NAMES = {c: c.name.lower() for c in CollisionClass}
LABEL_CLASS_CHOICES = tuple(name for c, name in COLLISION_CLASS_NAMES.items() if c != CollisionClass.NONE)
AT_FAULT_CLASSES = ("stopped_track", "active_front", "active_lateral_multi_lane")

STOPPED_SPEED_MPS = 0.05          # nuPlan's stopped_speed_threshold
BEHIND_ANGLE_RAD = 150.0 / 180.0 * jnp.pi   # nuPlan's is_agent_behind tolerance


def labelled_class_mask(names) -> jnp.ndarray:
    """Bool ``(len(CollisionClass),)``: which classes make the collision label."""
    unknown = set(names) - set(LABEL_CLASS_CHOICES)
    if unknown:
        raise ValueError(f"collision_label_classes: unknown {sorted(unknown)}; expected some of "
                         f"{list(LABEL_CLASS_CHOICES)}")
    return jnp.asarray([COLLISION_CLASS_NAMES[c] in names for c in CollisionClass])


def classify_contacts(ego, agent, *, margin_m: float):
    """The nuPlan class of each contact, at its first step.

    Args:
      ego: dict of (...) arrays at the contact step: ``rear_x``, ``rear_y`` (rear axle), ``x``, ``y`` (box
        centre), ``cos``, ``sin`` (heading), ``half_length``, ``half_width``, ``speed_mps`` and ``multi_lane``
        (bool, see the module docstring).
      agent: dict of (...) arrays at that step: ``x``, ``y``, ``cos``, ``sin``, ``half_length``,
        ``half_width``, ``speed_mps`` and ``agent_type`` (AgentType).
    Returns: int32 (...) CollisionClass (never NONE: mask it where there is no contact).
    """
    # The front edge as a box of zero length at the front bumper (Waymax draws it the same way).
    front_x = ego["x"] + ego["half_length"] * ego["cos"]
    front_y = ego["y"] + ego["half_length"] * ego["sin"]
    zero = jnp.zeros_like(front_x)
    front_distance, front_overlap = box_distance_and_overlap_parts(
        (front_x, front_y, ego["cos"], ego["sin"], zero, ego["half_width"]),
        (agent["x"], agent["y"], agent["cos"], agent["sin"], agent["half_length"], agent["half_width"]), xp=jnp)
    front_contact = front_overlap | (front_distance < margin_m)
    to_agent_x, to_agent_y = agent["x"] - ego["rear_x"], agent["y"] - ego["rear_y"]
    # Angle between the ego's heading and the direction to the agent: cos from the dot product.
    along = to_agent_x * ego["cos"] + to_agent_y * ego["sin"]
    across = -to_agent_x * ego["sin"] + to_agent_y * ego["cos"]
    behind = jnp.abs(jnp.arctan2(across, along)) > BEHIND_ANGLE_RAD
    track_stopped = (agent["speed_mps"] <= STOPPED_SPEED_MPS) | (agent["agent_type"] == AgentType.STATIC_OBJECT)
    lateral = jnp.where(ego["multi_lane"], CollisionClass.ACTIVE_LATERAL_MULTI_LANE,
                        CollisionClass.ACTIVE_LATERAL_IN_LANE)
    return jnp.where(ego["speed_mps"] <= STOPPED_SPEED_MPS, CollisionClass.STOPPED_EGO,
           jnp.where(track_stopped, CollisionClass.STOPPED_TRACK,
           jnp.where(behind, CollisionClass.ACTIVE_REAR,
           jnp.where(front_contact, CollisionClass.ACTIVE_FRONT, lateral)))).astype(jnp.int32)


def corners_in_several_lanes(corner_d_m, lane_width_m):
    """Whether a footprint's corners, at lateral offsets ``(..., 4)`` from the ego's lane centre, lie in
    different lanes (lanes ``lane_width_m`` wide, the ego's centred on 0). Returns bool (...)."""
    lane = jnp.floor(corner_d_m / lane_width_m + 0.5)
    return lane.max(-1) != lane.min(-1)


def collision_verdict(slot_agent, slot_first_step, ego: dict, agent_box, agent_speed_mps, agent_type, *,
                      margin_m: float, labelled, several_lanes_at) -> CollisionVerdict:
    """Classify every contact of :func:`~drivemrp.sim.rules.collision.check_collisions` and label from the classes.

    Args:
      slot_agent, slot_first_step: (N, k), its :class:`~drivemrp.sim.rules.results.Contacts`' checked agents and
        each one's first contact (-1 none).
      ego: dict of (N, F) arrays: ``rear_x``, ``rear_y``, ``x``, ``y``, ``cos``, ``sin``, ``speed_mps``; and
        ``half_length``, ``half_width`` (scalars).
      agent_box: (A, F, 5); agent_speed_mps: (A, F); agent_type: (A,).
      labelled: bool (len(CollisionClass),) from :func:`labelled_class_mask`.
      several_lanes_at: ``(steps (N, k)) -> bool (N, k)``, whether the ego is in several lanes or off the
        drivable area at those steps.
    Returns :class:`CollisionVerdict` (N,): collision (a labelled contact), any_contact, collision_class (of the
      reported contact: the first labelled one, else the first; NONE without contact), ego_multi_lane (at it),
      first_collision_step and collision_agent (of the reported contact, -1 none).
    """
    step = slot_first_step                                                                  # (N, k)
    hit = step >= 0
    safe_step = jnp.maximum(step, 0)

    def ego_at(name):
        return jnp.take_along_axis(ego[name], safe_step, axis=1)

    box = agent_box[slot_agent, safe_step]                                                  # (N, k, 5)
    multi_lane = several_lanes_at(safe_step)
    classes = classify_contacts(
        {**{k: ego_at(k) for k in ("rear_x", "rear_y", "x", "y", "cos", "sin", "speed_mps")},
         "half_length": ego["half_length"], "half_width": ego["half_width"], "multi_lane": multi_lane},
        {"x": box[..., 0], "y": box[..., 1], "cos": jnp.cos(box[..., 2]), "sin": jnp.sin(box[..., 2]),
         "half_length": box[..., 3] / 2, "half_width": box[..., 4] / 2,
         "speed_mps": agent_speed_mps[slot_agent, safe_step], "agent_type": agent_type[slot_agent]},
        margin_m=margin_m)
    classes = jnp.where(hit, classes, CollisionClass.NONE)
    is_labelled = hit & labelled[classes]
    num_steps = ego["x"].shape[1]
    k = step.shape[1]
    slots = jnp.arange(k, dtype=jnp.int32)
    # The reported contact: the earliest labelled one, else the earliest (ties: the lower slot).
    labelled_key = jnp.where(is_labelled, step * k + slots, num_steps * k).min(-1)
    any_key = jnp.where(hit, step * k + slots, num_steps * k).min(-1)
    key = jnp.where(labelled_key < num_steps * k, labelled_key, any_key)
    found = key < num_steps * k
    slot = key % k
    pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, 0]  # noqa: E731
    return CollisionVerdict(collision=is_labelled.any(-1), any_contact=hit.any(-1),
                            collision_class=jnp.where(found, pick(classes), CollisionClass.NONE).astype(jnp.int32),
                            ego_multi_lane=found & pick(multi_lane),
                            first_collision_step=jnp.where(found, key // k, -1),
                            collision_agent=jnp.where(found, pick(slot_agent), -1))


def footprint_in_several_lanes(d_m, relative_heading_rad, curvature_per_m, *, rear_to_center_m, length_m, width_m,
                               lane_width_m):
    """Whether the footprint's corners lie in different lanes, per step ``(N, F)``, from the rear axle's lateral
    offset ``d_m`` on the reference, its heading relative to the reference there and the reference's curvature:
    each corner's offset is the axle's plus the corner's own across the reference, less the reference's bend
    over the corner's distance ahead (``kappa x^2 / 2``, second order). Lanes as :func:`corners_in_several_lanes`.
    """
    ahead = jnp.asarray([rear_to_center_m + length_m / 2, rear_to_center_m - length_m / 2])    # front, rear
    side = jnp.asarray([width_m / 2, -width_m / 2])
    cos_r, sin_r = jnp.cos(relative_heading_rad)[..., None, None], jnp.sin(relative_heading_rad)[..., None, None]
    along, across = ahead[:, None], side[None, :]                                              # (2, 1), (1, 2)
    corner_d = (d_m[..., None, None] + along * sin_r + across * cos_r
                - curvature_per_m[..., None, None] * along ** 2 / 2)                           # (..., 2, 2)
    return corners_in_several_lanes(corner_d.reshape(corner_d.shape[:-2] + (4,)), lane_width_m)
