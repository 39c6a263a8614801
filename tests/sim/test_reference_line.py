"""The reference polyline: lanes continued through their successors, then smoothed."""

import numpy as np
import pytest

from drivemrp.sim.synthesis.frenet import build_reference_path
from drivemrp.sim.synthesis.reference_line import chain_lanes, distance_to_polyline, smooth_polyline


def _line(start, heading, length, count=11):
    t = np.linspace(0.0, length, count)[:, None]
    return np.asarray(start, float) + t * np.array([np.cos(heading), np.sin(heading)])


def _junction():
    """A 20 m lane ending at (20, 0): a straight successor, a right turn and lanes that must not join."""
    first = _line((0, 0), 0.0, 20.0)
    straight = _line((20, 0), 0.0, 30.0)
    right = np.concatenate([[[20.0, 0.0]], _line((21, -0.3), -0.6, 30.0)])
    far = _line((20, 2.0), 0.0, 30.0)               # starts 2 m away: a neighbour, not a successor
    oncoming = _line((20, 0), np.pi, 20.0)          # the other direction
    return [first, straight, right, far, oncoming]


def test_chain_follows_the_straightest_successor_without_a_goal():
    points, used = chain_lanes(_junction(), 0, join_m=1.0, max_turn_rad=0.8, min_length_m=45.0)
    assert used == [0, 1]
    assert points[-1] == pytest.approx([50.0, 0.0])
    assert np.all(np.diff(points[:, 0]) > 0)        # the shared end point is not repeated


def test_chain_follows_the_logged_end_where_there_is_one():
    lanes = _junction()
    goal = lanes[2][-4] + [0.3, 0.2]
    _, used = chain_lanes(lanes, 0, join_m=1.0, max_turn_rad=0.8, min_length_m=45.0, goal_xy=goal)
    assert used == [0, 2]
    # Once the goal lies on the chain, a further join is the straightest again (here: none left).
    _, used = chain_lanes(lanes, 0, join_m=1.0, max_turn_rad=0.8, min_length_m=45.0, goal_xy=np.array([10.0, 0.5]))
    assert used == [0, 1]


def test_chain_stops_when_long_enough_or_nothing_continues():
    lanes = _junction()
    assert chain_lanes(lanes, 0, join_m=1.0, max_turn_rad=0.8, min_length_m=15.0)[1] == [0]
    assert chain_lanes(lanes, 3, join_m=1.0, max_turn_rad=0.8, min_length_m=500.0)[1] == [3]
    assert chain_lanes(lanes, 0, join_m=1.0, max_turn_rad=0.2, min_length_m=500.0, goal_xy=lanes[2][-1])[1] == [0, 1]


def test_smoothing_removes_centimetre_noise_and_keeps_the_curve():
    rng = np.random.default_rng(0)
    radius = 40.0
    angle = np.linspace(0.0, 1.2, 60)
    truth = np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle))], -1)
    noisy = truth + rng.normal(0.0, 0.02, truth.shape)
    smooth = smooth_polyline(noisy, tolerance_m=0.05, spacing_m=0.5)
    assert max(distance_to_polyline(p, truth) for p in smooth) < 0.08
    curvature = {}
    for name, points in (("noisy", noisy), ("smooth", smooth)):
        _, _, kappa, length = build_reference_path(points, np.ones(len(points), bool), start_s_m=0.0, step_m=0.5,
                                                   num_points=90)
        curvature[name] = kappa[5:85]
    assert np.abs(curvature["smooth"] - 1 / radius).max() < 0.01
    assert np.abs(curvature["noisy"] - 1 / radius).max() > 5 * np.abs(curvature["smooth"] - 1 / radius).max()


def test_short_lines_come_back_as_they_are():
    line = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    np.testing.assert_array_equal(smooth_polyline(line, tolerance_m=0.05, spacing_m=0.5), line[[0, 2, 3]])
    np.testing.assert_array_equal(smooth_polyline(line[2:], tolerance_m=0.0, spacing_m=0.5), line[2:])


def test_a_lane_cut_into_pieces_prepares_like_the_whole_lane():
    """The ego lane of a procedural scene split into 12 m pieces: not skipped, the same reference line."""
    import jax

    from drivemrp.config import load_config
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
    from drivemrp.sim.sources.procedural.generator import generate_scene
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.model import stack_scenes
    from drivemrp.sim.synthesis.prepare import prepare_scenes
    from drivemrp.sim.synthesis.config import SimulatorConfig

    config, rules = SimulatorConfig(), RulesConfig()
    straight_roads = ["layout.weights={straight: 1.0, curve: 0.0, intersection: 0.0, merge: 0.0}"]
    scene, _ = generate_scene(load_config(ProceduralSceneConfig, None, straight_roads), 7, 0)
    whole = prepare_scenes(stack_scenes([scene]), config, rules)
    assert bool(whole.ok[0])
    road = jax.tree_util.tree_map(np.asarray, scene.road_map)
    xy, valid = road.lane_centerline_xy_m.copy(), road.lane_centerline_valid.copy()
    lane = int(np.argmin([distance_to_polyline(np.zeros(2), xy[k][valid[k]]) if valid[k].sum() >= 2 else np.inf
                          for k in range(len(xy))]))
    points = xy[lane][valid[lane]]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    dense = np.stack([np.interp(np.arange(0, arc[-1], 1.0), arc, points[:, c]) for c in (0, 1)], -1)
    pieces = [dense[i:i + 13] for i in range(0, len(dense) - 1, 12)]
    free = np.flatnonzero(~valid.any(-1))
    assert len(free) >= len(pieces) - 1, "the scene has no free lane slots for the test"
    for slot, piece in zip([lane, *free], pieces):
        xy[slot] = 0.0
        valid[slot] = False
        xy[slot, :len(piece)] = piece
        valid[slot, :len(piece)] = True
    cut = scene.replace(road_map=scene.road_map.replace(lane_centerline_xy_m=xy, lane_centerline_valid=valid))
    prepared = prepare_scenes(stack_scenes([cut]), config, rules)
    assert bool(prepared.ok[0])
    ahead = np.asarray(whole.ref_xy[0])[:200]    # the first 100 m
    assert max(distance_to_polyline(p, np.asarray(prepared.ref_xy[0])) for p in ahead) < 0.1
