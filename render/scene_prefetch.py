"""Scenes read and prepared in the worker pool, a few batches ahead of the simulator.

In ``drivemrp synth`` the main process runs the simulator and hands each scene's samples to the render
workers. Reading a scene (for the procedural source: generating it) and preparing it for the simulator (the
reference line, the line bins, the drivable-area raster) depend on that scene alone and cost more than the
simulator's share of it; done in the main process they left the workers waiting for work. So the same pool
does them: :class:`ScenePrefetch` keeps the scenes of the next batches queued there while the main process
simulates the current one. The results are the same bytes wherever they are computed (the functions are pure
in the scene's index), and come back in index order.

The drivable-area raster is nine tenths of a prepared scene's bytes (2 MB at the default size): sent back through
the pool's result pipe it kept both workers waiting on the pipe's lock. It goes through shared memory instead
(:class:`PrefetchShared`, one raster slot per scene in flight); the rest of the scene is pickled as usual.
"""

from __future__ import annotations

import ctypes
import dataclasses
from collections import deque
from collections.abc import Iterator
from itertools import islice
from typing import Any

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene.files import SceneSkippedError
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.prepare import prepare_scene, raster_shape

_STATE: dict = {}

SKIPPED = "skipped"   # what a task of a unit already done returns: its scene is not needed
NO_UNIT = -1          # the shared unit while no unit is drawn: every queued task is skipped


@dataclasses.dataclass
class PrefetchShared:
    """What the main process shares with the pool's workers (handed to them by the pool's initializer).

    ``current_unit``: a ``multiprocessing`` ``Value("i")``, the unit being drawn, so that its scenes read ahead
    after its quotas are filled are skipped, not prepared for nothing. ``slots``: a ``RawArray`` of
    ``num_slots * HR * WR`` floats, one drivable raster per slot (the raster shape of ``simulator``)."""

    current_unit: Any
    slots: Any
    simulator: SimulatorConfig

    def slot_view(self) -> np.ndarray:
        """The slots as float32 ``(num_slots, HR, WR)``, without a copy."""
        return np.frombuffer(self.slots, dtype=np.float32).reshape(-1, *raster_shape(self.simulator))


def prefetch_shared(context, simulator_config: SimulatorConfig, num_slots: int) -> PrefetchShared:
    """A :class:`PrefetchShared` from ``context`` (a ``multiprocessing`` context) with ``num_slots`` raster slots."""
    rows, cols = raster_shape(simulator_config)
    return PrefetchShared(current_unit=context.Value("i", NO_UNIT, lock=False),
                          slots=context.RawArray(ctypes.c_float, num_slots * rows * cols), simulator=simulator_config)


def init_scene_worker(source, simulator_config, rules_config, shared: PrefetchShared | None = None) -> None:
    """Process-pool initializer part: the scene source, the configs every scene is prepared with and what the main
    process shares (``None``: every task runs and returns its raster with the rest)."""
    _STATE.update(source=source, simulator=simulator_config, rules=rules_config, shared=shared,
                  slots=None if shared is None else shared.slot_view())


def init_synth_worker(config, out_dir: str, source, shared: PrefetchShared | None = None) -> None:
    """The initializer of ``drivemrp synth``'s pool: render and scene preparation in the same workers."""
    from drivemrp.render.sample_writer import init_worker

    init_worker(config, out_dir)
    init_scene_worker(source, config.simulator, config.rules, shared)


def read_scene(source, index: int):
    """``(scene, meta)`` of ``index``, or the error record saying why it cannot be used."""
    try:
        return source.scene(index)
    except SceneSkippedError as exc:
        return {"scene_index": int(index), "reason": "scene invalid", "error": str(exc)}
    except (DriveMRPError, ValueError, OSError) as exc:
        return {"scene_index": int(index), "reason": "scene unreadable", "error": str(exc)}


def read_and_prepare(index: int, unit: int | None = None, slot: int | None = None):
    """(In a worker.) ``(scene, meta, prepared)`` of scene ``index`` (``prepared``: its
    :func:`~drivemrp.sim.synthesis.prepare.prepare_scene` fields; with ``slot``, its drivable raster is in that
    raster slot and ``prepared["drivable_distance"]`` is ``slot``), or the error record of :func:`read_scene`;
    :data:`SKIPPED` where the main process has moved past ``unit`` (its quotas filled before this scene)."""
    shared = _STATE.get("shared")
    if unit is not None and shared is not None and shared.current_unit.value != unit:
        return SKIPPED
    item = read_scene(_STATE["source"], index)
    if isinstance(item, dict):
        return item
    scene, meta = item
    prepared = prepare_scene(scene, _STATE["simulator"], _STATE["rules"])
    if slot is not None and "drivable_distance" in prepared:
        _STATE["slots"][slot] = prepared["drivable_distance"]
        prepared["drivable_distance"] = slot
    return scene, meta, prepared


class ScenePrefetch:
    """The scenes of unit ``unit``'s ``indices`` in batches of ``batch_size``, each read and prepared in ``pool``
    (one task per scene, so the workers share a batch), with ``ahead`` batches queued behind the one taken
    (0 for a pool that runs a task when it is given, which would only do work that may not be needed).

    ``shared``: what the pool's workers were given (``None``: rasters come back with the rest, no task is
    skipped). Its slots must hold ``(ahead + 1) * batch_size`` rasters: batch ``k`` uses slot set
    ``k % (ahead + 1)``, written again only by batch ``k + ahead + 1``, which is queued after batch ``k`` has
    been taken and copied out. :meth:`close` waits for the tasks still queued, so that none writes into a slot
    the next prefetch uses."""

    def __init__(self, pool, indices: Iterator[int], batch_size: int, *, unit: int | None = None, ahead: int = 1,
                 shared: PrefetchShared | None = None):
        self.pool, self.indices, self.batch_size, self.unit, self.ahead = pool, iter(indices), batch_size, unit, ahead
        self.shared, self.slots = shared, None if shared is None else shared.slot_view()
        if self.slots is not None and len(self.slots) < (ahead + 1) * batch_size:
            raise ValueError(f"ScenePrefetch: {len(self.slots)} raster slots for {ahead + 1} batches of {batch_size}")
        if shared is not None:
            shared.current_unit.value = NO_UNIT if unit is None else unit
        self.queued: deque[list] = deque()
        self.batches_queued = 0
        for _ in range(ahead):
            self._queue_batch()

    def _queue_batch(self) -> None:
        first_slot = (self.batches_queued % (self.ahead + 1)) * self.batch_size
        batch = [self.pool.apply_async(read_and_prepare, (int(index), self.unit,
                                                          None if self.slots is None else first_slot + position))
                 for position, index in enumerate(islice(self.indices, self.batch_size))]
        if batch:
            self.queued.append(batch)
            self.batches_queued += 1

    def next_batch(self, read_ahead: bool = True) -> list:
        """The next batch's items, in index order (empty when the indices are used up): each
        ``(scene, meta, prepared)`` with its raster in ``prepared`` (copied out of its slot), or an error record.

        ``read_ahead=False``: queue nothing behind it (the caller expects this batch to be the unit's last: the
        workers would otherwise read and prepare a batch before the renders that end the unit, for nothing)."""
        if read_ahead or not self.queued:
            self._queue_batch()
        if read_ahead and self.ahead and len(self.queued) < 2:
            self._queue_batch()   # after a batch taken without read-ahead: this one, then the next behind it
        if not self.queued:
            return []
        items = [result.get() for result in self.queued.popleft()]
        if any(isinstance(item, str) for item in items):   # SKIPPED: cannot be while the unit is drawn
            raise DriveMRPError(f"unit {self.unit}: a scene of the unit being drawn was skipped as done")
        for item in items:
            if isinstance(item, tuple) and isinstance(item[2].get("drivable_distance"), int):
                item[2]["drivable_distance"] = self.slots[item[2]["drivable_distance"]].copy()
        return items

    def close(self) -> None:
        """Skip the tasks still queued (they return at once) and wait for them."""
        if self.shared is not None:
            self.shared.current_unit.value = NO_UNIT
        while self.queued:
            for result in self.queued.popleft():
                result.wait()
