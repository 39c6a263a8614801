"""Target estimation: for each scene and risk category, K candidate motions as Frenet polynomials.

Each candidate is a longitudinal profile ``s(t)`` and a lateral profile
``d(t)`` (quintic or quartic coefficients and a duration each) that start
from the ego's t0 state. The category is only the intent; the label comes
from the rules. Draws are seeded by the scene's key.

- ``no_risk``: a comfortable speed profile; lane keeping, or a lane change
  across a dashed line to the adjacent lane centre (lateral moves are sized so
  that the path bends less than ``lateral_curvature_budget_per_m`` at the
  ego's speed; at a crawl or when stopping the ego keeps its heading, and a
  stop holds once at rest); and, where the scene
  carries the ego's logged future (real logs), that future as the first
  candidate: scored exactly as driven (``sim/scoring``, no refit), its verdict
  recorded per scene.
  A share (``no_risk_twin_share``) are **contrast twins** of the risky motions,
  so that the ego's motion alone cannot tell the label: a lane change across a
  *dashed* line with the illegal one's lateral profile (past the line by
  ``beyond_line_m``), firm braking and brisk acceleration whose peaks stay just
  inside the thresholds, and a near miss that passes a reachable road user
  ``near_miss_clearance_m`` clear of its box. The rules decide as for any
  candidate: a twin that turns out risky is not kept as no risk.
- ``collision``: an agent (lead, cut-in, adjacent, crossing, pedestrian) and a
  hazard time t*, drawn jointly among the pairs the ego can reach; the ego's
  box centre meets the agent's future box centre at t*. A share
  (``collision_in_lane_share``) aims only at road users in the ego's path
  (within ``in_lane_m`` of its lateral offset at t*: a slowing or stopped lead,
  a crossing pedestrian or cyclist, a cut-in) with a moderate mean
  acceleration, so that collisions are not all sideways lunges that also
  speed up and cross lines.
- ``abnormal_deceleration``: braking at a mean 4.2-5.2 m/s^2 (to a stop or a large speed drop).
- ``abnormal_acceleration``: speeding up at a mean 2.6-4.2 m/s^2, capped at the maximum speed.
- ``illegal_lane_change``: a lateral move past the nearest solid / double-solid
  line or road edge on either side.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from drivemrp.sim.synthesis.polynomials import quartic_coefficients, quintic_coefficients
from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.scene.model import LineType
from drivemrp.sim.synthesis.config import CategoryConfig

CATEGORY_ORDER = (RiskLabel.NO_RISK, RiskLabel.COLLISION, RiskLabel.ABNORMAL_ACCELERATION,
                  RiskLabel.ABNORMAL_DECELERATION, RiskLabel.ILLEGAL_LANE_CHANGE)


# One uniform draw per candidate for each of these, all from a single PRNG call: on CPU each separate
# jax.random call is its own threefry loop, and seventeen of them cost more than the whole trajectory maths.
_DRAWS = ("comfort_accel", "lane_change", "lane_change_side", "lane_change_duration", "lane_keep_duration",
          "collision_pair", "hit_along", "hit_across", "speedup_accel", "speedup_duration", "speedup_lane_keep",
          "braking_decel", "braking_duration", "illegal_side", "beyond_line", "illegal_duration", "illegal_speed",
          "twin", "twin_kind", "twin_strength", "twin_duration", "twin_side", "twin_pair", "collision_mode")
# The no-risk twins, by the draw "twin_kind" in equal shares.
TWIN_KINDS = ("legal_lane_change", "firm_braking", "brisk_acceleration", "near_miss")


def _scaled(unit, bounds):
    """Uniform [0, 1) draws mapped onto [bounds[0], bounds[1])."""
    return bounds[0] + unit * (bounds[1] - bounds[0])


def _lateral(d0, d_dot0, d_target, duration):
    return quintic_coefficients(d0, d_dot0, 0.0, d_target, 0.0, 0.0, duration)


# The 0 -> 1 quintic with zero end rates, 10u^3 - 15u^4 + 6u^5 (u = t / T), has |d''(u)| at most 5.77: a
# lateral shift D over a distance L driven bends the path by about 5.77 D / L^2 at its sharpest.
_QUINTIC_PEAK_BEND = 5.77


def _lateral_room(v_start, v_end, duration, budget_per_m):
    """The largest lateral shift over ``duration`` (speed going from v_start to v_end) whose path curvature
    stays within ``budget_per_m``, reckoned at the slower of the two speeds (the bend is sharpest where the
    ego is slowest). A slow ego has little room: at a crawl it cannot move sideways."""
    distance = jnp.maximum(jnp.minimum(v_start, v_end), 0.0) * duration
    return budget_per_m * distance ** 2 / _QUINTIC_PEAK_BEND


class _Start:
    """The ego's t0 state on the reference and the scene's draws, shared by every category's sampler."""

    def __init__(self, p, draw: dict, config: CategoryConfig, horizon_s: float, count: int):
        self.p, self.draw, self.config, self.horizon_s, self.shape = p, draw, config, horizon_s, (count,)
        self.s0, self.d0 = p.ego_s0, p.ego_d0
        self.v0, self.a0, self.d_dot0 = p.ego_s_dot0, p.ego_s_ddot0, p.ego_d_dot0

    def scaled(self, name: str, bounds):
        return _scaled(self.draw[name], bounds)

    def toward_centre(self, v_end, duration):
        """Back to the lane centre as far as the speed allows (all the way unless the ego is slow)."""
        v0 = self.v0
        room = _lateral_room(v0, v0 + (v_end - v0) * jnp.minimum(duration / self.horizon_s, 1.0), duration,
                             self.config.lateral_curvature_budget_per_m)
        return self.d0 - jnp.clip(self.d0, -room, room)

    def lateral(self, d_target, duration):
        return _lateral(self.d0, self.d_dot0, d_target, duration)


def _no_risk(e: _Start) -> dict:
    """A comfortable speed, lane keeping or a legal (dashed) lane change where the speed gives it room; the
    logged future in the first slot where the scene has one."""
    p, config, horizon_s = e.p, e.config, e.horizon_s
    s0, d0, v0, a0, d_dot0 = e.s0, e.d0, e.v0, e.a0, e.d_dot0
    mean_accel = e.scaled("comfort_accel", config.comfort_accel_mps2)
    v_comfort = jnp.clip(v0 + mean_accel * horizon_s, 0.0, config.max_speed_mps)
    side = (e.draw["lane_change_side"] < 0.5).astype(jnp.int32)   # 0 left, 1 right
    dashed = (p.side_line_type[side] == LineType.DASHED) & jnp.isfinite(p.side_line_d[side])
    sign = jnp.where(side == 0, 1.0, -1.0)
    change_duration = e.scaled("lane_change_duration", config.lane_change_duration_s)
    v_change = jnp.maximum(v_comfort, config.min_lateral_move_speed_mps)
    change_room = _lateral_room(v0, v0 + (v_change - v0) * change_duration / horizon_s, change_duration,
                                config.lateral_curvature_budget_per_m)
    change = ((e.draw["lane_change"] < config.legal_lane_change_probability) & dashed
              & (jnp.abs(sign * p.lane_width - d0) <= change_room))
    v_target = jnp.where(change, v_change, v_comfort)
    keep_duration = e.scaled("lane_keep_duration", config.lane_keep_duration_s)
    d_duration = jnp.where(change, change_duration, keep_duration)
    d_target = jnp.where(change, sign * p.lane_width, e.toward_centre(v_target, keep_duration))
    # A comfortable stop (the drawn speed would fall below zero) ends when the drawn deceleration brings the
    # ego to rest, sooner if its own t0 deceleration would (a quartic stretched to the horizon dips into
    # reversing), and then holds: standing still is a no-risk motion too.
    stop_s = jnp.minimum(v0 / jnp.maximum(-mean_accel, 1e-3),
                         jnp.where(a0 < 0, 2 * v0 / jnp.maximum(-a0, 1e-3), horizon_s))
    stopping = ~change & (v0 + mean_accel * horizon_s <= 0.0)
    s_duration = jnp.where(stopping, jnp.clip(stop_s, 0.3, horizon_s), horizon_s)
    s_coeffs = quartic_coefficients(s0, v0, a0, v_target, 0.0, s_duration)
    d_coeffs = e.lateral(d_target, d_duration)
    # At a crawl, or coming to rest, there is no room to steer back: the ego keeps its heading, d rising with s
    # at the t0 rate (d(t) = d0 + slope (s(t) - s0) is a polynomial of the same degree: no sideways slide).
    crawl = ~change & ((v0 < config.crawl_speed_mps) | stopping)
    slope = jnp.where(v0 > 1e-3, d_dot0 / jnp.maximum(v0, 1e-3), 0.0)
    hold = slope * s_coeffs + jnp.zeros(6).at[0].set(1.0) * (d0 - slope * s0)
    d_coeffs = jnp.where(crawl[:, None], hold, d_coeffs)
    d_duration = jnp.where(crawl, s_duration, d_duration)
    # A share are contrast twins of the risky motions (a twin that has no target falls back to the comfortable one).
    twins = _twins(e)
    twin = (e.draw["twin"] < config.no_risk_twin_share) & twins["target_ok"]
    s_coeffs = jnp.where(twin[:, None], twins["s_coeffs"], s_coeffs)
    s_duration = jnp.where(twin, twins["s_duration"], s_duration)
    d_coeffs = jnp.where(twin[:, None], twins["d_coeffs"], d_coeffs)
    d_duration = jnp.where(twin, twins["d_duration"], d_duration)
    # The logged future (where the source has one) takes the first slot: the kernel draws an ordinary
    # candidate there, which synthesize() replaces by the log scored exactly as driven (sim/scoring).
    logged = (jnp.arange(e.shape[0]) == 0) & p.logged_ok
    return {"s_coeffs": s_coeffs, "s_duration": s_duration, "d_coeffs": d_coeffs, "d_duration": d_duration,
            "target_ok": jnp.ones(e.shape, bool), "logged_future": logged}


def _reachable_pairs(e: _Start):
    """(A, F) masks of the (agent, step) pairs the ego can reach at t*, and of those in its path with a
    moderate speed change; the agents' Frenet positions; the future times."""
    p, config = e.p, e.config
    s0, v0 = e.s0, e.v0
    agent_s, agent_d = p.agent_sd[..., 0], p.agent_sd[..., 1]                       # (A, F)
    t = p.future_time                                                                # (F,)
    gap = agent_s - s0 - p.ego_rear_to_center                                        # (A, F)
    needed_accel = 2 * (gap - v0 * t) / t ** 2
    final_speed = 2 * gap / t - v0
    reachable = (p.agent_valid & (t >= config.collision_time_s[0]) & (t <= config.collision_time_s[1])
                 & (jnp.abs(agent_d) <= config.collision_max_lateral_m) & (gap > 0.5)
                 & (needed_accel > -6.0) & (needed_accel < 4.0)
                 & (final_speed >= 0.0) & (final_speed <= config.max_speed_mps))
    low, high = config.moderate_accel_mps2
    in_path = (reachable & (jnp.abs(agent_d - e.d0) <= config.in_lane_m)
               & (needed_accel >= low) & (needed_accel <= high))
    return reachable, in_path, agent_s, agent_d, t


def _pick_pairs(mask, unit):
    """Per candidate, one (agent, step) pair uniformly among ``mask`` (A, F) by inverse CDF (a Gumbel draw per
    pair and candidate costs far more); returns agent (K,), step (K,), whether there is any."""
    num_steps = mask.shape[-1]
    cdf = jnp.cumsum(mask.reshape(-1).astype(jnp.float32))
    pick = jnp.clip(jnp.searchsorted(cdf, unit * jnp.maximum(cdf[-1], 1.0), side="right"), 0, cdf.shape[0] - 1)
    return pick // num_steps, pick % num_steps, jnp.broadcast_to(cdf[-1] > 0, unit.shape)


def _collision(e: _Start) -> dict:
    """An (agent, step) pair the ego can reach, drawn jointly; the ego's box centre meets the agent's at t*.
    A share aims only at road users in the ego's path with a moderate speed change (where there are any)."""
    p, config = e.p, e.config
    s0, v0, a0 = e.s0, e.v0, e.a0
    reachable, in_path, agent_s, agent_d, t = _reachable_pairs(e)
    aim_in_path = (e.draw["collision_mode"] < config.collision_in_lane_share) & in_path.any()
    # One CDF per mask (not one per candidate): a candidate takes its pair from the one its mode names.
    agent_any, step_any, _ = _pick_pairs(reachable, e.draw["collision_pair"])
    agent_path, step_path, _ = _pick_pairs(in_path, e.draw["collision_pair"])
    agent = jnp.where(aim_in_path, agent_path, agent_any)
    step = jnp.where(aim_in_path, step_path, step_any)
    hazard_time = t[step]
    box = p.agent_box[agent, step]                                                   # (K, 5)
    s_hit = agent_s[agent, step] - p.ego_rear_to_center + e.scaled("hit_along", (-0.25, 0.25)) * box[:, 3]
    d_hit = agent_d[agent, step] + e.scaled("hit_across", (-0.25, 0.25)) * box[:, 4]
    v_hit = jnp.clip(2 * (s_hit - s0) / hazard_time - v0, 0.0, config.max_speed_mps)
    return {"s_coeffs": quintic_coefficients(s0, v0, a0, s_hit, v_hit, 0.0, hazard_time),
            "s_duration": hazard_time, "d_coeffs": e.lateral(d_hit, hazard_time), "d_duration": hazard_time,
            "target_ok": jnp.broadcast_to(reachable.any(), e.shape) & reachable[agent, step],
            "target_agent": agent.astype(jnp.int32), "target_time_s": hazard_time}


def _twins(e: _Start) -> dict:
    """No-risk twins of the risky motions (see the module docstring), one kind per candidate."""
    p, config, horizon_s = e.p, e.config, e.horizon_s
    s0, v0, a0 = e.s0, e.v0, e.a0
    weights = [max(float(w), 0.0) for w in config.no_risk_twin_weights]             # in TWIN_KINDS order
    edges = jnp.asarray(np.cumsum(weights) / max(sum(weights), 1e-9))
    kind = jnp.minimum(jnp.searchsorted(edges, e.draw["twin_kind"], side="right"), len(TWIN_KINDS) - 1)
    strength, duration_draw = e.draw["twin_strength"], e.draw["twin_duration"]
    # Legal lane change with the illegal one's lateral profile: past a dashed line on a side that has one.
    side = (e.draw["twin_side"] < 0.5).astype(jnp.int32)
    dashed = (p.side_line_type == LineType.DASHED) & jnp.isfinite(p.side_line_d)       # (2,)
    side = jnp.where(dashed[side], side, 1 - side)
    sign = jnp.where(side == 0, 1.0, -1.0)
    change_d = p.side_line_d[side] + sign * _scaled(strength, config.beyond_line_m)
    change_duration = _scaled(duration_draw, config.lane_change_duration_s)
    v_change = jnp.maximum(v0 + (strength - 0.5) * 0.6 * horizon_s, config.min_lateral_move_speed_mps)
    # Firm braking and brisk acceleration just inside the thresholds.
    firm = _scaled(strength, config.firm_braking_decel_mps2)
    brake_duration = _scaled(duration_draw, config.braking_duration_s)
    v_brake = jnp.maximum(v0 - firm * brake_duration, 0.0)
    brake_duration = jnp.where(v_brake <= 0.0, jnp.maximum(v0 / firm, 0.3), brake_duration)
    brisk = _scaled(strength, config.brisk_accel_mps2)
    accel_duration = _scaled(duration_draw, config.speedup_duration_s)
    v_brisk = jnp.minimum(v0 + brisk * accel_duration, config.max_speed_mps)
    # Near miss: reach a road user's place at t*, beside its box by the drawn clearance.
    reachable, _, agent_s, agent_d, t = _reachable_pairs(e)
    agent, step, any_pair = _pick_pairs(reachable, e.draw["twin_pair"])
    box = p.agent_box[agent, step]
    beside = (box[:, 4] / 2 + p.ego_width / 2 + _scaled(strength, config.near_miss_clearance_m))
    miss_side = jnp.where(e.draw["twin_side"] < 0.5, 1.0, -1.0)
    hazard_time = t[step]
    s_miss = agent_s[agent, step] - p.ego_rear_to_center
    v_miss = jnp.clip(2 * (s_miss - s0) / hazard_time - v0, 0.0, config.max_speed_mps)
    lateral_keep = jnp.clip(0.6 * brake_duration, 0.5, horizon_s)
    options = {
        "s_coeffs": [quartic_coefficients(s0, v0, a0, v_change, 0.0, horizon_s),
                     quartic_coefficients(s0, v0, a0, v_brake, 0.0, brake_duration),
                     quartic_coefficients(s0, v0, a0, v_brisk, 0.0, accel_duration),
                     quintic_coefficients(s0, v0, a0, s_miss, v_miss, 0.0, hazard_time)],
        "s_duration": [jnp.full(e.shape, horizon_s), brake_duration, accel_duration, hazard_time],
        "d_coeffs": [e.lateral(jnp.nan_to_num(change_d), change_duration),
                     e.lateral(e.d0 + 0.3 * e.d_dot0, lateral_keep),
                     e.lateral(e.d0, jnp.full(e.shape, horizon_s)),
                     e.lateral(agent_d[agent, step] + miss_side * beside, hazard_time)],
        "d_duration": [change_duration, lateral_keep, jnp.full(e.shape, horizon_s), hazard_time],
        "target_ok": [jnp.broadcast_to(dashed[side], e.shape), jnp.broadcast_to(v0 >= config.min_braking_speed_mps,
                                                                                  e.shape),
                      v_brisk > v0 + 1.0, any_pair & reachable[agent, step]],
    }
    out = {}
    for name, values in options.items():
        stacked = jnp.stack([jnp.broadcast_to(v, values[0].shape) for v in values])     # (4, K, ...)
        out[name] = jnp.take_along_axis(stacked, kind.reshape((1, -1) + (1,) * (stacked.ndim - 2)), 0)[0]
    return out


def _speed_up(e: _Start) -> dict:
    """Abnormal acceleration: speed up hard for a while, keeping the lane."""
    config, v0 = e.config, e.v0
    accel = e.scaled("speedup_accel", config.speedup_accel_mps2)
    duration = e.scaled("speedup_duration", config.speedup_duration_s)
    v_up = jnp.minimum(v0 + accel * duration, config.max_speed_mps)
    lateral_duration = e.scaled("speedup_lane_keep", config.lane_keep_duration_s)
    return {"s_coeffs": quartic_coefficients(e.s0, v0, e.a0, v_up, 0.0, duration), "s_duration": duration,
            "d_coeffs": e.lateral(e.toward_centre(v_up, lateral_duration), lateral_duration),
            "d_duration": lateral_duration, "target_ok": v_up > v0 + 1.0}


def _braking(e: _Start) -> dict:
    """Abnormal deceleration: brake hard, to a stop or a large speed drop."""
    config, v0 = e.config, e.v0
    decel = e.scaled("braking_decel", config.braking_decel_mps2)
    duration = e.scaled("braking_duration", config.braking_duration_s)
    v_down = jnp.maximum(v0 - decel * duration, 0.0)
    duration = jnp.where(v_down <= 0.0, jnp.maximum(v0 / decel, 0.3), duration)
    # Hold the lane offset (just damp any drift) and finish before the ego slows right down: lateral
    # motion at a crawl is a sideways slide (curvature without bound), not braking.
    lateral_duration = jnp.clip(0.6 * duration, 0.5, e.horizon_s)
    return {"s_coeffs": quartic_coefficients(e.s0, v0, e.a0, v_down, 0.0, duration), "s_duration": duration,
            "d_coeffs": e.lateral(e.d0 + 0.3 * e.d_dot0, lateral_duration), "d_duration": lateral_duration,
            "target_ok": jnp.broadcast_to(v0 >= config.min_braking_speed_mps, e.shape)}


def _illegal_lane_change(e: _Start) -> dict:
    """Past the nearest illegal line on one side (the other if that side has none)."""
    p, config, horizon_s = e.p, e.config, e.horizon_s
    side = (e.draw["illegal_side"] < 0.5).astype(jnp.int32)
    has = jnp.isfinite(p.illegal_line_d)                                             # (2,)
    side = jnp.where(has[side], side, 1 - side)
    sign = jnp.where(side == 0, 1.0, -1.0)
    d_target = p.illegal_line_d[side] + sign * e.scaled("beyond_line", config.beyond_line_m)
    d_duration = e.scaled("illegal_duration", config.lane_change_duration_s)
    # The speed changes as comfortably as a no-risk candidate's would: a constant speed would give the label away.
    v_keep = jnp.maximum(e.v0 + e.scaled("illegal_speed", config.comfort_accel_mps2) * horizon_s,
                         config.min_lateral_move_speed_mps)
    return {"s_coeffs": quartic_coefficients(e.s0, e.v0, e.a0, v_keep, 0.0, horizon_s),
            "s_duration": jnp.full(e.shape, horizon_s),
            "d_coeffs": e.lateral(jnp.nan_to_num(d_target), d_duration), "d_duration": d_duration,
            "target_ok": has[side]}


_SAMPLERS = {RiskLabel.NO_RISK: _no_risk, RiskLabel.COLLISION: _collision,
             RiskLabel.ABNORMAL_ACCELERATION: _speed_up, RiskLabel.ABNORMAL_DECELERATION: _braking,
             RiskLabel.ILLEGAL_LANE_CHANGE: _illegal_lane_change}


def estimate_targets(p, key, *, config: CategoryConfig, step_m: float, horizon_s: float):
    """Candidates of one (unbatched) prepared scene ``p``.

    Returns dict of (5K, ...) arrays: s_coeffs (6), s_duration, d_coeffs (6), d_duration,
    intent (RiskLabel), target_ok, target_agent (-1), target_time_s, logged_future (bool).
    """
    K = config.candidates_per_category
    start = _Start(p, dict(zip(_DRAWS, jax.random.uniform(key, (len(_DRAWS), K)))), config, horizon_s, K)
    by_category = {category: _SAMPLERS[category](start) for category in CATEGORY_ORDER}
    out = {}
    for name in ("s_coeffs", "s_duration", "d_coeffs", "d_duration", "target_ok"):
        out[name] = jnp.concatenate([jnp.broadcast_to(by_category[c][name], by_category[c][name].shape)
                                     for c in CATEGORY_ORDER])
    out["intent"] = jnp.concatenate([jnp.full((K,), int(c), jnp.int32) for c in CATEGORY_ORDER])
    for name, fill, dtype in (("target_agent", -1, jnp.int32), ("target_time_s", -1.0, jnp.float32),
                              ("logged_future", False, bool)):
        out[name] = jnp.concatenate([by_category[c].get(name, jnp.full((K,), fill, dtype)).astype(dtype)
                                     for c in CATEGORY_ORDER])
    return out
