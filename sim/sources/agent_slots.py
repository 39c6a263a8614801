"""A scene's agent slots: which tracked objects of a log fill them, and the one writer every source uses.

Boxes are rows of a log (one per track per sweep); a scene samples some sweeps
onto its time grid. Slots go to the tracks present at t0 first, nearest first,
then to those seen only in the history or future, nearest first.
"""

from __future__ import annotations

import numpy as np


def steps_of_boxes(box_sweep: np.ndarray, nearest_sweep: np.ndarray, step_valid: np.ndarray) -> np.ndarray:
    """The grid step of each box ``(N,)`` (-1 where its sweep is not on the scene's grid).

    ``nearest_sweep (T,)`` is the sweep index that fills each grid step, ``step_valid (T,)`` whether it does.
    """
    step_of_sweep = np.full(max(int(nearest_sweep.max()), int(box_sweep.max(initial=0))) + 1, -1, np.int64)
    step_of_sweep[nearest_sweep[step_valid]] = np.flatnonzero(step_valid)
    return step_of_sweep[box_sweep]


def assign_agent_slots(track_inverse: np.ndarray, step: np.ndarray, x_m: np.ndarray, y_m: np.ndarray,
                       current_step: int, max_agents: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slots for the boxes of one scene (all arrays ``(N,)``, positions in the t0 ego frame).

    Returns ``chosen`` (track indices in slot order), ``reference`` (per chosen track, the box whose size and
    type describe it: the t0 box, else its first one) and ``slot`` (per box, -1 for tracks left out).
    """
    num_tracks = int(track_inverse.max()) + 1 if len(track_inverse) else 0
    now = step == current_step
    reference = np.full(num_tracks, -1, np.int64)
    reference[track_inverse[now]] = np.flatnonzero(now)
    first = np.full(num_tracks, len(step), np.int64)
    np.minimum.at(first, track_inverse, np.arange(len(step)))
    absent = reference < 0
    reference = np.where(absent, first, reference)
    chosen = np.lexsort((np.hypot(x_m[reference], y_m[reference]), absent))[:max_agents]
    slot_of_track = np.full(num_tracks, -1, np.int64)
    slot_of_track[chosen] = np.arange(len(chosen))
    return chosen, reference[chosen], slot_of_track[track_inverse]


def write_agent_slots(flat: dict, slot: np.ndarray, step: np.ndarray, *, x_m, y_m, heading_rad, vx_mps=None,
                      vy_mps=None, length_m, width_m, height_m, agent_type) -> None:
    """The one writer of a scene's agent slots (``flat``: the scene's ``agents.*`` arrays, ``(A, T)``).

    Observations ``(K,)``: agent ``slot`` at grid ``step`` in the t0 ego frame (``x_m``, ``y_m``,
    ``heading_rad``, and ``vx_mps``, ``vy_mps`` where the source has them; a source that derives velocities
    from the slots writes them after) become valid states. Per slot ``(n,)``, slots 0..n-1: the box size and
    the agent type; track ids are 1..n in slot order (the source keeps its own ids beside them).
    """
    flat["agents.x_m"][slot, step] = x_m
    flat["agents.y_m"][slot, step] = y_m
    flat["agents.heading_rad"][slot, step] = heading_rad
    if vx_mps is not None:
        flat["agents.vx_mps"][slot, step] = vx_mps
        flat["agents.vy_mps"][slot, step] = vy_mps
    flat["agents.valid"][slot, step] = True
    n = len(agent_type)
    flat["agents.length_m"][:n] = length_m
    flat["agents.width_m"][:n] = width_m
    flat["agents.height_m"][:n] = height_m
    flat["agents.agent_type"][:n] = agent_type
    flat["agents.track_id"][:n] = np.arange(1, n + 1)
