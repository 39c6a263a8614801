"""Scenes read and prepared in the worker pool give the simulator exactly what preparing them in place gives."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from drivemrp.render import scene_prefetch
from drivemrp.render.scene_prefetch import (NO_UNIT, SKIPPED, ScenePrefetch, init_scene_worker, prefetch_shared,
                                            read_and_prepare)
from drivemrp.render.scene_sources import ProceduralSource
from drivemrp.render.synth_config import SynthConfig
from drivemrp.sim.scene.model import stack_scenes
from drivemrp.sim.synthesis.prepare import assemble_prepared, prepare_scene, prepare_scenes


@pytest.fixture(scope="module")
def config() -> SynthConfig:
    return SynthConfig()


@pytest.fixture(scope="module")
def source(config) -> ProceduralSource:
    return ProceduralSource(config.procedural, 3)


def _same_prepared(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for name in a:
        np.testing.assert_array_equal(np.asarray(a[name]), np.asarray(b[name]), err_msg=name)


def test_assembled_per_scene_preparation_is_the_batch_preparation(config, source):
    scenes = [source.scene(i)[0] for i in range(3)]
    batch = stack_scenes(scenes)
    per_scene = [prepare_scene(s, config.simulator, config.rules) for s in scenes]
    assembled = assemble_prepared(batch, per_scene, config.simulator)
    whole = prepare_scenes(batch, config.simulator, config.rules)
    for name, value in vars(whole).items():
        np.testing.assert_array_equal(np.asarray(getattr(assembled, name)), np.asarray(value), err_msg=name)


@pytest.mark.parametrize("read_ahead", [(True,), (False, True), (True, False, False, True)])
def test_pool_prefetch_through_raster_slots_matches_preparing_in_place(config, source, read_ahead):
    """Seven scenes in batches of two, one batch ahead: every slot set is written more than once (4 batches, 2
    sets), so a slot reused before its batch was copied out would show as another scene's raster; batches taken
    without read-ahead between others (``read_ahead``, cycled) change nothing."""
    context = multiprocessing.get_context("spawn")
    shared = prefetch_shared(context, config.simulator, 2 * 2)
    with context.Pool(2, initializer=init_scene_worker,
                      initargs=(source, config.simulator, config.rules, shared)) as pool:
        prefetch = ScenePrefetch(pool, iter(range(7)), 2, unit=5, ahead=1, shared=shared)
        batches = []
        while batch := prefetch.next_batch(read_ahead=read_ahead[len(batches) % len(read_ahead)]):
            batches.append(batch)
        prefetch.close()
        assert shared.current_unit.value == NO_UNIT
    assert [len(b) for b in batches] == [2, 2, 2, 1]
    items = [item for batch in batches for item in batch]
    for index, (scene, meta, prepared) in enumerate(items):
        expected_scene, expected_meta = source.scene(index)
        assert meta == expected_meta
        np.testing.assert_array_equal(np.asarray(scene.agents.x_m), np.asarray(expected_scene.agents.x_m))
        assert isinstance(prepared["drivable_distance"], np.ndarray)
        _same_prepared(prepared, prepare_scene(expected_scene, config.simulator, config.rules))
    rasters = [item[2]["drivable_distance"] for item in items]
    assert not any(np.array_equal(rasters[i], rasters[i + 2]) for i in range(5))   # the scenes differ


def test_tasks_of_a_unit_no_longer_drawn_are_skipped(config, source, monkeypatch):
    context = multiprocessing.get_context("spawn")
    shared = prefetch_shared(context, config.simulator, 1)
    monkeypatch.setattr(scene_prefetch, "_STATE", {})
    init_scene_worker(source, config.simulator, config.rules, shared)
    shared.current_unit.value = 4
    assert read_and_prepare(0, unit=3) == SKIPPED
    scene, meta, prepared = read_and_prepare(0, unit=4, slot=0)
    assert prepared["drivable_distance"] == 0
    np.testing.assert_array_equal(shared.slot_view()[0], prepare_scene(scene, config.simulator,
                                                                       config.rules)["drivable_distance"])


def test_too_few_raster_slots_are_refused(config):
    shared = prefetch_shared(multiprocessing.get_context("spawn"), config.simulator, 3)
    with pytest.raises(ValueError, match="3 raster slots for 2 batches of 2"):
        ScenePrefetch(None, iter([]), 2, ahead=1, shared=shared)


class _CountingPool:
    """Runs a task when its result is asked for, and counts the tasks given."""

    def __init__(self):
        self.given = 0

    def apply_async(self, func, args):
        self.given += 1
        return _Later(func, args)


class _Later:
    def __init__(self, func, args):
        self.func, self.args = func, args

    def get(self):
        return self.func(*self.args)

    def wait(self):
        return None


def test_a_batch_taken_without_read_ahead_queues_nothing_behind_it(config, source, monkeypatch):
    """The unit's expected last batch: the workers are given no reads that would only be skipped or wasted."""
    monkeypatch.setattr(scene_prefetch, "_STATE", {})
    init_scene_worker(source, config.simulator, config.rules, None)
    pool = _CountingPool()
    prefetch = ScenePrefetch(pool, iter(range(6)), 2, unit=1, ahead=1)
    assert pool.given == 2                                     # batch 0 queued at the start
    assert [m.scene_id for _, m, _ in prefetch.next_batch()] == [source.scene(i)[1].scene_id for i in (0, 1)]
    assert pool.given == 4                                     # batch 1 read ahead
    prefetch.next_batch(read_ahead=False)
    assert pool.given == 4                                     # nothing behind batch 1
    third = prefetch.next_batch(read_ahead=False)              # not queued yet: read now
    assert pool.given == 6 and [m.scene_id for _, m, _ in third] == [source.scene(i)[1].scene_id for i in (4, 5)]
    assert prefetch.next_batch() == []
