"""Collision: the ego footprint against every agent box at every future step.

Semantics: a collision is an ego-agent pair at the same step whose exact
Euclidean box distance is below ``collision_margin_m`` (overlap counts as
distance 0; with a zero margin, boxes that only touch do not collide).

A cheap pre-filter ranks agents per candidate by a lower bound on the
distance (centre distance minus both bounding radii, at window centres every
``window`` steps, less the most both can move in half a window); only the
``top_k`` nearest agents get the exact test at every step. An agent absent at a
window centre is placed at its nearest present step and its reach widened by
the steps between, so the bound holds for tracks that start, end or drop out
mid-window too (ranking such an agent as far would break the bound: up to
17 m over the true distance on tracks with gaps). An agent outside the
top-k has a lower bound at least that of all k checked agents, so a
collision can be missed only when k agents all come within the margin by the
bound yet none collides; ``prefilter_saturated`` flags exactly those
candidates (a conservative flag: about 15 % of candidates in default traffic
with the default window of 8 steps, while against an exhaustive check of every
agent 0.03 % of labels differed in dense traffic, 64 scenes x 320 candidates).
Synthesis stores the flag with every sample and counts it, and checks the candidates it would keep with the
flag against every agent (:func:`any_contact_exhaustive`, on the host): one in contact is dropped.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from drivemrp.sim.geometry import box_distance_and_overlap, box_distance_and_overlap_parts
from drivemrp.sim.rules.results import Contacts

_FAR_M = 1e6


def prefilter_bounds(ego_box, agent_box, agent_valid, *, window: int):
    """``(N, A)``: a lower bound of each agent's distance to each candidate's footprint over the horizon (see
    the module docstring). Boxes as :func:`check_collisions` takes them."""
    num_steps = ego_box.shape[1]
    ego_x, ego_y = ego_box[..., 0], ego_box[..., 1]                                          # (N, F)
    agent_x, agent_y = agent_box[..., 0], agent_box[..., 1]                                  # (A, F)
    # Window centres every `window` steps: within half a window of a centre, the distance can shrink by at
    # most both boxes' largest per-step motion times the offset.
    centres = np.arange(min(window // 2, num_steps - 1), num_steps, window)
    reach_steps = float(window // 2)
    ego_move = jnp.sqrt(jnp.diff(ego_x, axis=1) ** 2 + jnp.diff(ego_y, axis=1) ** 2).max(-1, initial=0.0)  # (N, ,)
    agent_step = jnp.sqrt(jnp.diff(agent_x, axis=1) ** 2 + jnp.diff(agent_y, axis=1) ** 2)
    agent_move = jnp.where(agent_valid[:, 1:] & agent_valid[:, :-1], agent_step, 0.0).max(-1, initial=0.0)  # (A,)
    radius_ego = 0.5 * jnp.hypot(ego_box[:, centres, 3], ego_box[:, centres, 4])              # (N, Nw)
    # An agent absent at a window centre stands at its nearest present step, ``gap`` steps away, and its reach
    # grows by the gap: the bound stays a lower bound for tracks that start, end or drop out mid-window.
    offset = np.abs(np.arange(num_steps)[None, :] - centres[:, None])                        # (Nw, F)
    gap_cost = jnp.where(agent_valid[:, None, :], offset[None], 2 * num_steps)               # (A, Nw, F)
    anchor = jnp.argmin(gap_cost, -1)                                                       # (A, Nw)
    gap = jnp.take_along_axis(gap_cost, anchor[..., None], -1)[..., 0]                      # (A, Nw)

    def at_anchor(field):  # (A, F) -> (A, Nw)
        return jnp.take_along_axis(field, anchor, 1)

    radius_agent = 0.5 * jnp.hypot(at_anchor(agent_box[..., 3]), at_anchor(agent_box[..., 4]))  # (A, Nw)
    # Shape: (N, Nw, A), agents innermost. The ego's own reach is subtracted after the min over
    # windows (it does not depend on the window); agents never present stay near _FAR_M.
    dx = ego_x[:, centres, None] - at_anchor(agent_x).T[None]
    dy = ego_y[:, centres, None] - at_anchor(agent_y).T[None]
    agent_slack = (radius_agent + (reach_steps + gap) * agent_move[:, None]).T               # (Nw, A)
    bound = jnp.sqrt(dx * dx + dy * dy) - radius_ego[..., None] - agent_slack[None]
    bound = jnp.where(agent_valid.any(-1)[None, None, :], bound, _FAR_M)
    return bound.min(1) - reach_steps * ego_move[:, None]                                    # (N, A)


def exact_contacts(ego_box, agent_box, agent_valid, nearest, *, margin_m: float, ego_cos_sin=None, ego_valid=None):
    """The exact box distance of each candidate to its ``nearest`` agents ``(N, k)`` at every step, and the
    contacts: ``(distance_m, hit)``, each ``(N, k, F)`` (distance _FAR_M where a step is not checked)."""
    # Box fields as separate arrays: the long axes (steps, agents) stay innermost, where XLA vectorises;
    # a trailing axis of 5 fields would not.
    ego_x, ego_y, ego_heading = ego_box[..., 0], ego_box[..., 1], ego_box[..., 2]             # (N, F)
    agent_x, agent_y, agent_heading = agent_box[..., 0], agent_box[..., 1], agent_box[..., 2]  # (A, F)

    def pick(field):  # (A, F) -> (N, k, F)
        return jnp.asarray(field).at[nearest].get(mode="promise_in_bounds")

    ego_cos, ego_sin = ego_cos_sin if ego_cos_sin is not None else (jnp.cos(ego_heading), jnp.sin(ego_heading))
    ego_parts = tuple(v[:, None] for v in (ego_x, ego_y, ego_cos, ego_sin,
                                           ego_box[..., 3] / 2, ego_box[..., 4] / 2))         # (N, 1, F)
    agent_parts = tuple(pick(v) for v in (agent_x, agent_y, jnp.cos(agent_heading), jnp.sin(agent_heading),
                                          agent_box[..., 3] / 2, agent_box[..., 4] / 2))       # (N, k, F)
    valid = pick(agent_valid)
    if ego_valid is not None:
        valid = valid & ego_valid[:, None, :]
    exact, overlap = box_distance_and_overlap_parts(ego_parts, agent_parts, xp=jnp)          # (N, k, F)
    exact = jnp.where(valid, exact, _FAR_M)
    return exact, ((exact < margin_m) | overlap) & valid


def first_contacts(exact, hit, nearest) -> Contacts:
    """The first contact, the closest approach and each checked agent's first contact, from
    :func:`exact_contacts`' ``(N, k, F)`` arrays and the checked agents ``nearest`` ``(N, k)``."""
    num_steps, k = exact.shape[2], exact.shape[1]
    # Integer min-reductions instead of argmax/gathers over (N, k, F): the first hit step per checked
    # agent, then the earliest over agents (ties: the lower slot).
    steps = jnp.arange(num_steps, dtype=jnp.int32)
    first_per_agent = jnp.where(hit, steps, num_steps).min(-1)                              # (N, k)
    slots = jnp.arange(k, dtype=jnp.int32)
    first_key = (first_per_agent * k + slots).min(-1)                                       # (N, ,)
    first_step = first_key // k
    any_hit = first_step < num_steps
    collision_slot = first_key % k
    per_agent_min = exact.min(-1)                                                           # (N, k)
    best = jnp.argmin(per_agent_min, axis=-1)
    min_distance = per_agent_min.min(-1)
    # When the closest approach happens: the first step at which the closest agent is at that distance.
    closest_row = jnp.take_along_axis(exact, best[:, None, None], axis=1)[:, 0]             # (N, F)
    closest_step = jnp.where(closest_row <= min_distance[:, None], steps, num_steps).min(-1)
    has_agent = min_distance < _FAR_M
    return Contacts(
        collision=any_hit, min_distance_m=jnp.where(has_agent, min_distance, jnp.inf),
        closest_step=jnp.where(has_agent, closest_step, -1),
        closest_agent=jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, 0], -1),
        first_collision_step=jnp.where(any_hit, first_step, -1),
        collision_agent=jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, 0], -1),
        slot_agent=nearest.astype(jnp.int32),
        slot_first_step=jnp.where(first_per_agent < num_steps, first_per_agent, -1))


def check_collisions(ego_box, agent_box, agent_valid, *, margin_m: float, top_k: int, window: int = 8,
                     report_saturation: bool = True, ego_cos_sin=None, ego_valid=None,
                     report_bound: bool = False) -> Contacts:
    """The pre-filter bound, the exact contacts of the ``top_k`` nearest agents, the first contact.

    Args:
      ego_box: (N, F, 5) ego footprint (centre x, y, heading, length, width) per candidate and step.
      agent_box: (A, F, 5); agent_valid: (A, F).
      ego_cos_sin: the ego headings' (cos, sin), each (N, F), when the caller has them.
      ego_valid: (N, F) bool, the steps to check (a given trajectory shorter than the horizon holds its last
        pose on the rest, which keeps the pre-filter's bound valid); None: every step.
    Returns :class:`Contacts`; with ``report_saturation`` its ``prefilter_saturated`` (candidates whose verdict
      the pre-filter cannot vouch for), with ``report_bound`` (diagnostics and tests) its ``prefilter_bound_m``.
      :mod:`drivemrp.sim.rules.collision_class` classifies every contact from ``slot_agent`` and
      ``slot_first_step``.
    """
    agent_bound = prefilter_bounds(ego_box, agent_box, agent_valid, window=window)           # (N, A)
    # Shape: (N, k) -> the k agents with the smallest bound over time.
    k = min(top_k, agent_box.shape[0])
    _, nearest = jax.lax.top_k(-agent_bound, k)
    exact, hit = exact_contacts(ego_box, agent_box, agent_valid, nearest, margin_m=margin_m,
                                ego_cos_sin=ego_cos_sin, ego_valid=ego_valid)
    contacts = first_contacts(exact, hit, nearest)
    saturated = None
    if report_saturation:
        # The k-th smallest bound is below the margin exactly when k or more bounds are: a count, which
        # fuses with the bound itself (reading top_k's values, or gathering them, is several times slower).
        saturated = ((agent_bound < margin_m).sum(-1) >= k) & ~contacts.collision
    return contacts.replace(prefilter_saturated=saturated, prefilter_bound_m=agent_bound if report_bound else None)


def any_contact_exhaustive(ego_box: np.ndarray, agent_box: np.ndarray, agent_valid: np.ndarray, *,
                           margin_m: float) -> np.ndarray:
    """On the host, with every agent: whether each candidate comes within ``margin_m`` of any agent at any step.

    For the candidates whose verdict the pre-filter cannot vouch for (``prefilter_saturated``): in dense traffic
    more than ``top_k`` agents can sit within the bound while the one that is hit ranks past them.

    Args: ego_box (R, F, 5); agent_box (R, A, F, 5) and agent_valid (R, A, F), each candidate's scene's agents.
    Returns: (R,) bool.
    """
    ego_box, agent_box = np.asarray(ego_box, np.float64), np.asarray(agent_box, np.float64)
    ego = np.broadcast_to(ego_box[:, None], agent_box.shape)                                   # (R, A, F, 5)
    # Bounding circles first (a cheap bound that never exceeds the true distance); the exact test for the rest.
    reach = 0.5 * (np.hypot(ego[..., 3], ego[..., 4]) + np.hypot(agent_box[..., 3], agent_box[..., 4]))
    near = np.asarray(agent_valid, bool) & (
        np.hypot(ego[..., 0] - agent_box[..., 0], ego[..., 1] - agent_box[..., 1]) - reach < margin_m)
    hit = np.zeros(ego_box.shape[0], bool)
    r, a, f = np.nonzero(near)
    if len(r):
        distance, overlap = box_distance_and_overlap(ego[r, a, f], agent_box[r, a, f])
        close = (distance < margin_m) | overlap   # as the kernel's exact test
        hit[r[close]] = True
    return hit
