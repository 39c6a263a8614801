"""The line-segment index never leaves out a segment the footprint can reach: a full bin widens the table.

Kept to its nearest ``segments_per_bin`` segments, a junction's bin (stop lines and the crossing road's edges rank
nearest) dropped a road edge 1.9 m from the path, and a swerving candidate crossed it unseen.
"""

import dataclasses

import numpy as np

from drivemrp.config import load_config
from drivemrp.sim.geometry import box_corners
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import index_scene, stack_scenes
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.prepare import assemble_prepared, bin_slots, prepare_scene
from tests.shapely_footprints import illegal_lines_crossed

RULES = RulesConfig()


def _narrow(config: SimulatorConfig, slots: int) -> SimulatorConfig:
    return dataclasses.replace(config, map_index=dataclasses.replace(config.map_index, segments_per_bin=slots))


def _bin_members(prepared: dict) -> list[set[int]]:
    return [set(row[row >= 0].tolist()) for row in prepared["seg_bins"]]


def test_bins_hold_every_reachable_segment_whatever_the_slot_count(procedural_scenes):
    wide = _narrow(SimulatorConfig(), 256)
    narrow = _narrow(SimulatorConfig(), 2)
    widened = 0
    for scene, _ in procedural_scenes[:40]:
        a, b = prepare_scene(scene, wide, RULES), prepare_scene(scene, narrow, RULES)
        if "seg_bins" not in a:
            continue
        assert _bin_members(a) == _bin_members(b)
        assert b["seg_bins"].shape[1] in (2, 4, 8, 16, 32, 64) and b["bin_segments"].shape[1] == b["seg_bins"].shape[1]
        widened += b["seg_bins"].shape[1] > 2
    assert widened >= 10
    assert bin_slots(narrow, 0) == 2 and bin_slots(narrow, 3) == 4 and bin_slots(narrow, 9) == 16


def test_a_batch_takes_the_width_of_its_fullest_bin(procedural_scenes):
    config = _narrow(SimulatorConfig(), 2)
    chosen = [scene for scene, _ in procedural_scenes[:12]]
    prepared = [prepare_scene(scene, config, RULES) for scene in chosen]
    batch = assemble_prepared(stack_scenes(chosen), prepared, config)
    width = max(p["seg_bins"].shape[1] for p in prepared if "seg_bins" in p)
    assert batch.seg_bins.shape[-1] == batch.bin_segments.shape[-2] == batch.bin_types.shape[-1] == width
    for b, p in enumerate(prepared):
        if "seg_bins" in p:
            narrow = p["seg_bins"].shape[1]
            assert np.array_equal(batch.seg_bins[b, :, :narrow], p["seg_bins"])
            assert (batch.seg_bins[b, :, narrow:] == -1).all() and (batch.bin_types[b, :, narrow:] == -1).all()


def _crossed_by_shapely(scene, x, y, heading) -> bool:
    r2c = float(scene.ego.rear_axle_to_center_m)
    length, width = float(scene.ego.length_m), float(scene.ego.width_m)
    corners = box_corners(x + r2c * np.cos(heading), y + r2c * np.sin(heading), heading, length, width)
    return illegal_lines_crossed(scene.road_map, corners, box_corners(r2c, 0.0, 0.0, length, width))


def test_swerving_paths_cross_the_lines_shapely_finds_with_two_slots_a_bin(procedural_scenes):
    """Synthesized paths swayed sideways by up to 2 m (towards edges no bin's nearest two would hold), scored as
    given with two slots a bin: every crossing shapely finds, the scorer finds."""
    config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=4"])
    scenes = stack_scenes([scene for scene, _ in procedural_scenes[:16]])
    batch = synthesize(scenes, config, RULES, seed=3)
    scene_index = np.asarray(batch.arrays["scene_index"])
    rows = np.array([np.flatnonzero(scene_index == s)[:4] for s in range(16) if (scene_index == s).sum() >= 4])
    kept_scenes = [s for s in range(16) if (scene_index == s).sum() >= 4]
    t = batch.future_time_s
    rng = np.random.default_rng(2)
    sway = rng.uniform(-2.0, 2.0, rows.shape)[..., None] * np.sin(np.pi * t / t[-1]) ** 2
    a = batch.arrays
    given = GivenTrajectories(time_s=t, x_m=a["trajectory.x_m"][rows], y_m=a["trajectory.y_m"][rows] + sway,
                              heading_rad=a["trajectory.heading_rad"][rows])
    chosen = stack_scenes([index_scene(scenes, s) for s in kept_scenes])
    scores = score_trajectories(chosen, given, config=_narrow(config, 2), rules=RULES)
    crossings = 0
    for row in range(len(scores)):
        b, n = divmod(row, rows.shape[1])
        expected = _crossed_by_shapely(index_scene(chosen, b), given.x_m[b, n], given.y_m[b, n],
                                       given.heading_rad[b, n])
        assert bool(scores.arrays["line.crossed"][row]) == expected, row
        crossings += expected
    assert crossings >= 5
