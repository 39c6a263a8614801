"""What each rule returns: one typed record per rule (chex dataclasses, pytrees that pass through ``jit`` and
``vmap``), fields named with their units, shapes per candidate ``(N,)`` unless a field says otherwise.

The kernels compose them into the sim -> render record's columns with :func:`result_columns`, the one place
where a rule's field becomes a dotted column name (``collision.min_distance_m``;
:mod:`drivemrp.sim.synthesis.sample_values` reads them back).
"""

from __future__ import annotations

import dataclasses

import chex

Array = chex.Array


@chex.dataclass(frozen=True, mappable_dataclass=False)
class Contacts:
    """:func:`~drivemrp.sim.rules.collision.check_collisions`: every contact within the margin, unclassified."""

    collision: Array              # bool: some checked agent comes within the margin
    min_distance_m: Array         # the closest approach to any checked agent (inf: none present)
    closest_step: Array           # when it happens (future step index, -1 none)
    closest_agent: Array          # agent index (-1 none)
    first_collision_step: Array   # the first contact (-1 none)
    collision_agent: Array        # its agent (-1 none)
    slot_agent: Array             # (N, k) the exactly checked agents
    slot_first_step: Array        # (N, k) each one's first contact (-1 none)
    prefilter_saturated: Array | None = None   # the pre-filter cannot vouch for the verdict (report_saturation)
    prefilter_bound_m: Array | None = None     # (N, A) the pre-filter's lower bounds (report_bound)


@chex.dataclass(frozen=True, mappable_dataclass=False)
class CollisionVerdict:
    """:func:`~drivemrp.sim.rules.collision_class.collision_verdict`: the contacts classified as nuPlan does."""

    collision: Array              # bool: a contact of a labelled class
    any_contact: Array            # bool: any contact at all
    collision_class: Array        # CollisionClass of the reported contact (NONE without one)
    ego_multi_lane: Array         # bool: the ego in several lanes (or off the drivable area) at it
    first_collision_step: Array   # the reported contact's step (-1 none)
    collision_agent: Array        # its agent (-1 none)


@chex.dataclass(frozen=True, mappable_dataclass=False)
class LongitudinalResult:
    """:func:`~drivemrp.sim.rules.longitudinal.check_longitudinal`."""

    abnormal_acceleration: Array  # bool: above the limit for the minimum duration
    abnormal_deceleration: Array  # bool: below the limit for the minimum duration
    peak_accel_mps2: Array
    peak_decel_mps2: Array
    accel_over_s: Array           # the longest run above the limit, s
    decel_over_s: Array
    accel_start_step: Array       # the first sustained run's start (-1 none)
    decel_start_step: Array


@chex.dataclass(frozen=True, mappable_dataclass=False)
class LineCrossingResult:
    """:func:`~drivemrp.sim.rules.lane_crossing.check_line_crossings`."""

    crossed: Array                # bool: a footprint corner crosses a solid line or road edge
    first_cross_step: Array       # the step (t0 = 0) the first crossing ends at (-1 none)
    crossed_line_type: Array      # LineType of that line (-1 none)


@chex.dataclass(frozen=True, mappable_dataclass=False)
class DrivableResult:
    """:func:`~drivemrp.sim.rules.drivable_area.check_drivable_area`."""

    departed: Array               # bool: a corner farther out than the tolerance
    max_departure_m: Array        # the farthest corner's distance outside
    first_departure_step: Array   # (-1 none)
    step_departure_m: Array       # (N, F) the farthest corner per step (for the collision classes)


@chex.dataclass(frozen=True, mappable_dataclass=False)
class FeasibilityResult:
    """:func:`~drivemrp.sim.rules.feasibility.check_feasibility`."""

    feasible: Array               # bool
    reason: Array                 # Infeasible: the first limit broken
    max_abs_accel_mps2: Array     # total (longitudinal and lateral) acceleration
    max_jerk_mps3: Array
    max_curvature_per_m: Array


def result_columns(prefix: str, result, *, skip: tuple[str, ...] = ()) -> dict:
    """``{"PREFIX.FIELD": value}`` of a rule's record, fields that are None or in ``skip`` left out."""
    return {f"{prefix}.{field.name}": getattr(result, field.name) for field in dataclasses.fields(result)
            if field.name not in skip and getattr(result, field.name) is not None}
