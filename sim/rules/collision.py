"""Collision: the ego footprint against every agent box at every future step.

Semantics: a collision is an ego-agent pair at the same step whose exact
Euclidean box distance is below ``collision_margin_m`` (overlap counts as
distance 0; with a zero margin, boxes that only touch do not collide).

A cheap pre-filter ranks agents per candidate by a lower bound on the
distance (centre distance minus both bounding radii, at window centres every
``window`` steps, less the most both can move in half a window); only the
``top_k`` nearest agents get the exact test at every step. (An agent observed
only between window centres is ranked as far.) An agent outside the
top-k has a lower bound at least that of all k checked agents, so a
collision can be missed only when k agents all come within the margin by the
bound yet none collides; ``prefilter_saturated`` flags exactly those
candidates (a conservative flag: about 15 % of candidates in default traffic
with the default window of 8 steps, while against an exhaustive check of every
agent 0.03 % of labels differed in dense traffic, 64 scenes x 320 candidates).
Synthesis stores the flag with every sample and counts it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from drivemrp.sim.geometry import box_distance_and_overlap

_FAR_M = 1e6


def check_collisions(ego_box, agent_box, agent_valid, *, margin_m: float, top_k: int, window: int = 8,
                     report_saturation: bool = True):
    """Args:
      ego_box: (C, F, 5) ego footprint (centre x, y, heading, length, width) per candidate and step.
      agent_box: (A, F, 5); agent_valid: (A, F).
    Returns dict of (C,): collision (bool), min_distance_m, closest_agent (index, -1 none),
      first_collision_step (-1 none), collision_agent (index, -1 none) and, with ``report_saturation``,
      prefilter_saturated (candidates whose verdict the pre-filter cannot vouch for).
    """
    num_steps = ego_box.shape[1]
    # Pre-filter on window centres every `window` steps: within half a window of a centre, the
    # distance can shrink by at most both boxes' largest per-step motion times the offset.
    centres = jnp.arange(min(window // 2, num_steps - 1), num_steps, window)
    reach_steps = float(window // 2)
    ego_move = jnp.sqrt((jnp.diff(ego_box[..., :2], axis=1) ** 2).sum(-1)).max(-1, initial=0.0)    # (C,)
    agent_step = jnp.sqrt((jnp.diff(agent_box[..., :2], axis=1) ** 2).sum(-1))
    agent_move = jnp.where(agent_valid[:, 1:] & agent_valid[:, :-1], agent_step, 0.0).max(-1, initial=0.0)
    ego_c, agent_c = ego_box[:, centres], agent_box[:, centres]                                  # (C, W, 5), (A, W, 5)
    # Shape: (C, A, W) centre distances; bounding radii are half diagonals.
    delta = ego_c[:, None, :, :2] - agent_c[None, :, :, :2]
    centre = jnp.sqrt((delta ** 2).sum(-1))
    radius_ego = 0.5 * jnp.hypot(ego_c[..., 3], ego_c[..., 4])                                  # (C, W)
    radius_agent = 0.5 * jnp.hypot(agent_c[..., 3], agent_c[..., 4])                            # (A, W)
    bound = (centre - radius_ego[:, None, :] - radius_agent[None]
             - reach_steps * (ego_move[:, None, None] + agent_move[None, :, None]))
    bound = jnp.where(agent_valid[None, :, centres], bound, _FAR_M)
    # Shape: (C, A) -> the k agents with the smallest bound over time.
    k = min(top_k, agent_box.shape[0])
    agent_bound = bound.min(-1)                                              # (C, A)
    _, nearest = jax.lax.top_k(-agent_bound, k)                              # (C, k)
    boxes = jnp.asarray(agent_box).at[nearest].get(mode="promise_in_bounds")             # (C, k, F, 5)
    valid = jnp.asarray(agent_valid).at[nearest].get(mode="promise_in_bounds")           # (C, k, F)
    ego_cs = (jnp.cos(ego_box[..., 2])[:, None], jnp.sin(ego_box[..., 2])[:, None])          # (C, 1, F)
    agent_cos, agent_sin = jnp.cos(agent_box[..., 2]), jnp.sin(agent_box[..., 2])             # (A, F)
    exact, overlap = box_distance_and_overlap(ego_box[:, None], boxes, xp=jnp, cos_sin_a=ego_cs,
                                              cos_sin_b=(agent_cos.at[nearest].get(mode="promise_in_bounds"),
                                                         agent_sin.at[nearest].get(mode="promise_in_bounds")))  # (C, k, F)
    exact = jnp.where(valid, exact, _FAR_M)
    hit = ((exact < margin_m) | overlap) & valid
    # Integer min-reductions instead of argmax/gathers over (C, k, F): the first hit step per checked
    # agent, then the earliest over agents (ties: the lower slot).
    steps = jnp.arange(num_steps, dtype=jnp.int32)
    first_per_agent = jnp.where(hit, steps, num_steps).min(-1)                              # (C, k)
    slots = jnp.arange(k, dtype=jnp.int32)
    first_key = (first_per_agent * k + slots).min(-1)                                       # (C,)
    first_step = first_key // k
    any_hit = first_step < num_steps
    collision_slot = first_key % k
    per_agent_min = exact.min(-1)                                                           # (C, k)
    best = jnp.argmin(per_agent_min, axis=-1)
    min_distance = per_agent_min.min(-1)
    first_step = jnp.where(any_hit, first_step, -1)
    collision_agent = jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, 0], -1)
    has_agent = min_distance < _FAR_M
    out = {"collision": any_hit,
           "min_distance_m": jnp.where(has_agent, min_distance, jnp.inf),
           "closest_agent": jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, 0], -1),
           "first_collision_step": first_step,
           "collision_agent": collision_agent}
    if report_saturation:
        # The k-th smallest bound is below the margin exactly when k or more bounds are: a count, which
        # fuses with the bound itself (reading top_k's values, or gathering them, is several times slower).
        out["prefilter_saturated"] = ((agent_bound < margin_m).sum(-1) >= k) & ~any_hit
    return out
