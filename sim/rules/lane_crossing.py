"""Illegal line crossing: a footprint corner crosses a line segment of an illegal type.

Semantics: between consecutive steps each corner moves along a straight
segment; a crossing is a proper intersection of that motion with a line
segment (strict: a corner that stops exactly on a line has not crossed it),
see :func:`drivemrp.sim.geometry.segments_cross`. A corner already across a
line at t0 only counts if it crosses again.

Only the segments listed in the arc-length bin of the ego's rear axle at the
start of each step are tested; the bins are built
(:mod:`drivemrp.sim.synthesis.prepare`) so that they hold every illegal
segment the footprint can reach within one step (a full bin widens the table).
"""

from __future__ import annotations

import jax.numpy as jnp

from drivemrp.sim.geometry import segments_cross
from drivemrp.sim.rules.results import LineCrossingResult


_EMPTY_SLOT_M = 1e6  # empty bin slots hold a degenerate segment this far away: it can never be crossed


def bin_segment_table(seg_start, seg_end, seg_type, seg_bins):
    """Per-bin segment coordinates ``(NB, M, 4)`` and types ``(NB, M)`` (-1 empty), NumPy, built once per scene."""
    import numpy as np

    safe = np.maximum(seg_bins, 0)
    table = np.concatenate([seg_start[safe], seg_end[safe]], axis=-1).astype(np.float32)
    table[seg_bins < 0] = _EMPTY_SLOT_M
    return table, np.where(seg_bins >= 0, seg_type[safe], -1).astype(np.int32)


def widen_bin_table(table, types, slots: int):
    """A bin table ``(NB, M, 4)`` / ``(NB, M)`` padded with empty slots to ``(NB, slots, ...)`` (a batch's scenes
    share the width of its fullest bin)."""
    import numpy as np

    extra = slots - table.shape[1]
    if extra <= 0:
        return table, types
    return (np.concatenate([table, np.full((table.shape[0], extra, 4), _EMPTY_SLOT_M, table.dtype)], axis=1),
            np.concatenate([types, np.full((types.shape[0], extra), -1, types.dtype)], axis=1))


def check_line_crossings(corners, ego_s, bin_segments, bin_types, *, bin_m: float):
    """Args:
      corners: (N, F + 1, 4, 2) footprint corners at t0 and every future step.
      ego_s: (N, F + 1) rear-axle arc length on the reference line.
      bin_segments: (NB, M, 4) segment (x0, y0, x1, y1) per bin slot; bin_types: (NB, M), -1 empty.
    Returns :class:`LineCrossingResult` (N,): crossed, first_cross_step (index of the step the crossing ends
      at, -1), crossed_line_type (-1).
    """
    num_bins = bin_segments.shape[0]
    bin_index = jnp.clip(jnp.floor(ego_s[:, :-1] / bin_m), 0, num_bins - 1).astype(jnp.int32)   # (N, F)
    segments = jnp.asarray(bin_segments).at[bin_index].get(mode="promise_in_bounds")                   # (N, F, M, 4)
    q0, q1 = segments[..., None, :, :2], segments[..., None, :, 2:]                          # (N, F, 1, M, 2)
    p0, p1 = corners[:, :-1, :, None], corners[:, 1:, :, None]                              # (N, F, 4, 1, 2)
    cross = segments_cross(p0, p1, q0, q1, xp=jnp)                                          # (N, F, 4, M)
    per_slot = cross.any(axis=2)                                                            # (N, F, M)
    # The first crossing as one integer min-reduction over (step, slot) keys (no argmax / gathers).
    steps, slots = per_slot.shape[1], per_slot.shape[2]
    keys = (jnp.arange(steps, dtype=jnp.int32)[:, None] * slots + jnp.arange(slots, dtype=jnp.int32))
    first_key = jnp.where(per_slot, keys, steps * slots).min(axis=(1, 2))                    # (N, ,)
    crossed = first_key < steps * slots
    first, slot = jnp.minimum(first_key // slots, steps - 1), first_key % slots
    first_bin = jnp.take_along_axis(bin_index, first[:, None], axis=1)[:, 0]
    return LineCrossingResult(crossed=crossed, first_cross_step=jnp.where(crossed, first + 1, -1),
                              crossed_line_type=jnp.where(crossed, bin_types[first_bin, slot], -1))
