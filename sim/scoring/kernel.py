"""The jitted scoring kernel: given trajectories of a batch of scenes -> every rule's values and the labels.

The rules are the synthesis kernel's own functions (:mod:`drivemrp.sim.rules`) on the same prepared scenes
(:mod:`drivemrp.sim.synthesis.prepare`); only the trajectories differ: here they are the given poses with
their derived kinematics (:mod:`.kinematics`), where synthesis draws Frenet polynomials. The output has the
synthesis kernel's columns (so a scored candidate renders like a synthesized one) and a few of its own
(``scored_steps``, ``reversing``).

Shape symbols: ``B`` scenes, ``N`` candidates per scene, ``Ts`` given samples, ``F`` the rules' future steps.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from drivemrp.sim.geometry import corners_from_cos_sin
from drivemrp.sim.rules.collision import check_collisions
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.rules.drivable_area import check_drivable_area, exact_distance_outside
from drivemrp.sim.rules.feasibility import check_feasibility
from drivemrp.sim.rules.labels import label_flags, primary_label
from drivemrp.sim.rules.lane_crossing import check_line_crossings
from drivemrp.sim.rules.longitudinal import check_longitudinal
from drivemrp.sim.rules.results import result_columns
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.scoring.kinematics import given_kinematics
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.frenet import project_near_jax
from drivemrp.sim.synthesis.kernel import TRAJECTORY_FIELDS, classified_collisions, several_lanes_per_step
from drivemrp.sim.synthesis.prepare import PreparedScenes, raster_geometry

# Kinematic fields that are rates: zero where a step is not scored (the pose there is held).
_RATES = ("accel_lon_mps2", "accel_lat_mps2", "jerk_mps3", "jerk_lon_mps3", "curvature_per_m")


def _on_rules_grid(kin: dict, scored_steps: int, num_future: int) -> dict:
    """Kinematics at t0 and the scored steps (N, 1 + scored) -> t0 and every future step (N, F + 1): steps past
    the given horizon hold the last scored pose, with zero rates. Returns them and ``step_valid`` (N, F)."""
    out = {}
    for name, window in kin.items():
        pad = num_future - scored_steps
        if pad:
            tail = jnp.zeros_like(window[:, -1:]) if name in _RATES or name == "reversing" else window[:, -1:]
            window = jnp.concatenate([window, jnp.repeat(tail, pad, axis=1)], axis=1)
        out[name] = window
    step_valid = jnp.broadcast_to(jnp.arange(num_future) < scored_steps, out["x_m"][:, 1:].shape)
    return out, step_valid


def _largest_k_indices(values, k: int):
    """Indices ``(..., k)`` of the ``k`` largest of ``values`` ``(..., n)`` along the last axis, largest first
    (ties: the lower index first), as :func:`jax.lax.top_k` orders them. By ranks: each element's rank is the
    count of elements ahead of it, slot j takes the element of rank j. For short axes (tens) this is a few
    vectorised compares, where XLA's CPU TopK sorts row by row (about 3x slower at (1280, 30) -> 8)."""
    n = values.shape[-1]
    if k >= n:
        return jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32), values.shape)
    index = jnp.arange(n, dtype=jnp.int32)
    other, this = values[..., :, None], values[..., None, :]                                 # (..., n, n)
    ahead = (other > this) | ((other == this) & (index[:, None] < index))                    # [j, i]: j ahead of i
    rank = ahead.sum(-2, dtype=jnp.int32)                                                   # (..., n)
    slot_of = rank[..., :, None] == jnp.arange(k, dtype=jnp.int32)                           # (..., n, k)
    return jnp.where(slot_of, index[:, None], 0).sum(-2, dtype=jnp.int32)


def _exact_drivable(p: PreparedScenes, corners, step_valid, *, origin_xy, resolution_m: float, tolerance_m: float,
                    points: int):
    """The drivable rule with the farthest point made exact: the raster finds each candidate's farthest
    corner-steps (its ``points / 4`` farthest steps, every corner of each), the boundary edges give their
    exact distances (:func:`exact_distance_outside`), whose largest is the reported departure and decides the
    flag. Scenes whose boundary did not fit ``drivable_edges`` keep the raster's values (error under a cell).
    Corners (N, F, 4, 2); returns a :class:`DrivableResult`."""
    drivable = check_drivable_area(p.drivable_distance, corners, origin_xy=origin_xy, resolution_m=resolution_m,
                                   tolerance_m=tolerance_m)
    if points == 0:
        return drivable
    N, C = corners.shape[0], corners.shape[2]
    # The farthest steps by the raster, every corner of each: the true farthest corner-step is among them
    # unless more steps than that come within the raster's error band of it (then all their values are close
    # anyway). Ranking steps, not corner-steps, keeps the selection short (30 values, not 120). A held
    # (unscored) step ranks last and is picked only when fewer steps are scored than slots; it holds the last
    # scored pose, so its exact distance is one already counted.
    raster = jnp.where(step_valid, drivable.step_departure_m, -1.0)                       # (N, F)
    steps = _largest_k_indices(raster, -(-points // C))                                       # (N, k)
    points = jnp.take_along_axis(corners, steps[:, :, None, None], axis=1).reshape(N, -1, 2)  # (N, 4k, 2)
    per_point = exact_distance_outside(p.drivable_edges, points)                            # (N, 4k)
    exact = per_point.max(-1)
    farthest = jnp.take_along_axis(steps, (jnp.argmax(per_point, axis=-1) // C)[:, None], axis=1)[:, 0]
    departed = jnp.where(p.drivable_edges_ok, exact > tolerance_m, drivable.departed)
    first = jnp.where(drivable.first_departure_step >= 0, drivable.first_departure_step, farthest)
    return drivable.replace(departed=departed,
                            max_departure_m=jnp.where(p.drivable_edges_ok, exact, drivable.max_departure_m),
                            first_departure_step=jnp.where(departed, first, -1))


def _score_scene(p: PreparedScenes, given: dict, *, scored_steps: int, config: SimulatorConfig,
                 rules: RulesConfig, scoring: ScoringConfig, dt_s: float) -> dict:
    """Every rule on one scene's given trajectories (N, ...)."""
    kin = given_kinematics(given["maps"], given["x_m"], given["y_m"], heading_rad=given.get("heading_rad"), speed_mps=given.get("speed_mps"),
                           initial_heading_rad=0.0,   # the ego frame's x axis: the heading at t0, the first row
                           standstill_speed_mps=scoring.standstill_speed_mps,
                           curvature_min_speed_mps=scoring.curvature_min_speed_mps)
    num_future = p.future_time.shape[-1]
    traj, step_valid = _on_rules_grid(kin, scored_steps, num_future)                       # (N, F + 1), (N, F)
    traj["centre_x_m"] = traj["x_m"] + p.ego_rear_to_center * traj["cos_heading"]
    traj["centre_y_m"] = traj["y_m"] + p.ego_rear_to_center * traj["sin_heading"]
    corners = corners_from_cos_sin(traj["centre_x_m"], traj["centre_y_m"], traj["cos_heading"], traj["sin_heading"],
                                   p.ego_length, p.ego_width, xp=jnp)                      # (N, F + 1, 4, 2)
    heading = traj["heading_rad"]
    ego_box = jnp.stack([traj["centre_x_m"], traj["centre_y_m"], heading, jnp.broadcast_to(p.ego_length, heading.shape),
                         jnp.broadcast_to(p.ego_width, heading.shape)], -1)
    future = {name: value[:, 1:] for name, value in traj.items()}
    contacts = check_collisions(ego_box[:, 1:], p.agent_box, p.agent_valid, margin_m=rules.collision_margin_m,
                                top_k=scoring.top_k_agents, report_saturation=True, report_bound=True,
                                ego_cos_sin=(future["cos_heading"], future["sin_heading"]), ego_valid=step_valid)
    # Here "saturated" is "more road users within the bound than were checked exactly", contact or not: a
    # contact found among the nearest may not be the first one (its step, road user and class decide the label),
    # and with exact_where_saturated the API scores those candidates again against every road user.
    checked = min(scoring.top_k_agents, p.agent_box.shape[-3])
    contacts = contacts.replace(prefilter_saturated=(contacts.prefilter_bound_m < rules.collision_margin_m).sum(-1)
                                > checked, prefilter_bound_m=None)
    # Frenet s, d of the rear axle (line bins, lanes): from the ego's s at t0 plus the distance driven.
    travelled = jnp.concatenate([jnp.zeros_like(traj["x_m"][:, :1]), jnp.cumsum(
        jnp.hypot(jnp.diff(traj["x_m"], axis=1), jnp.diff(traj["y_m"], axis=1)), axis=1)], axis=1)
    s, d = project_near_jax(p.ref_xy, p.ref_heading, p.ref_curvature, config.reference.step_m,
                            jnp.stack([traj["x_m"], traj["y_m"]], -1), p.ego_s0 + travelled)  # (N, F + 1)
    x0, y0, resolution = raster_geometry(config)
    drivable = _exact_drivable(p, corners[:, 1:], step_valid, origin_xy=(x0, y0), resolution_m=resolution,
                               tolerance_m=rules.drivable_tolerance_m, points=scoring.exact_drivable_points)
    several_lanes = several_lanes_per_step(p, s, d, heading, drivable.step_departure_m, config=config,
                                           rules=rules)
    collision, collision_columns = classified_collisions(p, contacts, future, several_lanes, rules=rules)
    longitudinal = check_longitudinal(future["accel_lon_mps2"], dt_s=dt_s,
                                      max_accel_mps2=rules.max_longitudinal_accel_mps2,
                                      min_accel_mps2=rules.min_longitudinal_accel_mps2,
                                      min_duration_s=rules.accel_min_duration_s)
    crossing = check_line_crossings(corners, s, p.bin_segments, p.bin_types, bin_m=config.map_index.line_bin_m)
    feasibility = check_feasibility(future, jnp.where(future["reversing"], -1.0, 1.0),
                                    max_accel_mps2=rules.feasible_max_accel_mps2,
                                    max_jerk_mps3=rules.feasible_max_jerk_mps3,
                                    max_curvature_per_m=rules.feasible_max_curvature_per_m,
                                    allow_reversing=rules.allow_reversing)
    flags = label_flags(collision.collision, crossing.crossed | drivable.departed,
                        longitudinal.abnormal_deceleration, longitudinal.abnormal_acceleration)
    label = primary_label(flags)
    speed = traj["speed_mps"]
    step_length = jnp.hypot(jnp.diff(traj["x_m"], axis=1), jnp.diff(traj["y_m"], axis=1))
    features = {"speed_initial_mps": speed[:, 0], "speed_min_mps": speed.min(-1), "speed_max_mps": speed.max(-1),
                "speed_final_mps": speed[:, -1], "max_lateral_offset_m": jnp.abs(d - d[:, :1]).max(-1),
                "final_lateral_offset_m": d[:, -1] - d[:, 0], "heading_change_rad": heading[:, -1] - heading[:, 0],
                "distance_travelled_m": step_length.sum(-1)}
    n = label.shape[0]
    return {"intent": label, "target_ok": jnp.broadcast_to(p.ok, (n,)), "target_agent": jnp.full(n, -1, jnp.int32),
            "target_time_s": jnp.full(n, jnp.nan), "logged_future": jnp.zeros(n, bool),
            "label": label, "flags": flags, "feasible": feasibility.feasible,
            "infeasible_reason": feasibility.reason, "scored_steps": jnp.full(n, scored_steps, jnp.int32),
            "reversing": future["reversing"].any(-1),
            **collision_columns, **result_columns("longitudinal", longitudinal), **result_columns("line", crossing),
            **result_columns("drivable", drivable, skip=("step_departure_m",)),
            **result_columns("feasibility", feasibility, skip=("feasible", "reason")),
            **{f"feature.{k}": v for k, v in features.items()},
            **{f"trajectory.{k}": future[k] for k in TRAJECTORY_FIELDS}}


@functools.lru_cache(maxsize=32)
def compiled_score_kernel(config: SimulatorConfig, rules: RulesConfig, scoring: ScoringConfig, dt_s: float,
                          scored_steps: int):
    """Jitted ``(PreparedScenes (B,), given dict of (B, N, ...) arrays and shared maps) -> dict of (B, N, ...)``."""
    per_scene = functools.partial(_score_scene, scored_steps=scored_steps, config=config,
                                  rules=rules, scoring=scoring, dt_s=dt_s)

    def batch(prepared, given, shared):
        # Small vmapped groups of scenes, as in synthesis: one group's working set stays in cache.
        return jax.lax.map(lambda item: per_scene(item[0], {**item[1], **shared}), (prepared, given), batch_size=2)

    return jax.jit(batch)
