"""Scoring given trajectories: against shapely on the given poses, against the synthesis kernel's own
labels, and on the kinematics cases a refit gets wrong (standstill, reversing, coarse grids, short horizons)."""

import numpy as np
import pytest
import shapely

from drivemrp.config import load_config
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.geometry import box_corners
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import drivable_rings, index_scene, stack_scenes
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.kernel import synthesize
from tests.shapely_footprints import illegal_lines_crossed

CONFIG = load_config(SimulatorConfig, None, ["categories.candidates_per_category=6"])
RULES = RulesConfig()
PER_SCENE = 6


@pytest.fixture(scope="module")
def synthesized(procedural_scenes):
    """Synthesized candidates of 30 scenes, PER_SCENE per scene: realistic paths near agents and lines."""
    scenes = stack_scenes([scene for scene, _ in procedural_scenes[:60]])
    batch = synthesize(scenes, CONFIG, RULES, seed=5)
    rows_by_scene: dict[int, list[int]] = {}
    for row, scene_index in enumerate(batch.arrays["scene_index"]):
        rows_by_scene.setdefault(int(scene_index), []).append(row)
    chosen = [s for s, rows in rows_by_scene.items() if len(rows) >= PER_SCENE][:30]
    rows = np.array([rows_by_scene[s][:PER_SCENE] for s in chosen])
    return stack_scenes([index_scene(scenes, s) for s in chosen]), batch, rows


def _given(batch, rows, *, heading=True, dx=None):
    a = batch.arrays
    x, y = a["trajectory.x_m"][rows], a["trajectory.y_m"][rows]
    if dx is not None:
        x, y = x + dx[0], y + dx[1]
    return GivenTrajectories(time_s=batch.future_time_s, x_m=x, y_m=y,
                             heading_rad=a["trajectory.heading_rad"][rows] if heading else None)


def test_synthesized_candidates_scored_as_given_keep_their_labels(synthesized):
    """The kernel's analytic kinematics vs finite differences of its poses: the same verdict nearly always
    (a few sit on a threshold, where the smoothing window's shaving of a peak can tip them)."""
    scenes, batch, rows = synthesized
    scores = score_trajectories(scenes, _given(batch, rows, heading=False), config=CONFIG)
    expected = batch.arrays["label"][rows]
    assert (scores.labels == expected).mean() >= 0.97
    assert scores.arrays["feasible"].mean() >= 0.97
    accel_error = np.abs(scores.arrays["trajectory.accel_lon_mps2"]
                         - batch.arrays["trajectory.accel_lon_mps2"][rows].reshape(-1, 30))
    assert np.median(accel_error) < 0.1


def _shapely_recheck(scene, x, y, heading, rules):
    """Rule values from the given poses with shapely: no helper of ours but the box corners."""
    r2c = float(scene.ego.rear_axle_to_center_m)
    length, width = float(scene.ego.length_m), float(scene.ego.width_m)
    corners = box_corners(x + r2c * np.cos(heading), y + r2c * np.sin(heading), heading, length, width)  # (F, 4, 2)
    ego = shapely.polygons(corners)
    t0, agents = scene.current_index, scene.agents
    min_distance, closest_step = np.inf, -1
    for step in range(len(x)):
        rows = np.flatnonzero(np.asarray(agents.valid[:, t0 + 1 + step]))
        if len(rows):
            boxes = box_corners(agents.x_m[rows, t0 + 1 + step], agents.y_m[rows, t0 + 1 + step],
                                agents.heading_rad[rows, t0 + 1 + step], agents.length_m[rows], agents.width_m[rows])
            distance = float(shapely.distance(ego[step], shapely.polygons(boxes)).min())
            if distance < min_distance - 1e-4:
                min_distance, closest_step = distance, step
    road = scene.road_map
    crossed = illegal_lines_crossed(road, corners, box_corners(r2c, 0.0, 0.0, length, width))
    outer, holes = drivable_rings(road)
    area = shapely.difference(shapely.union_all([shapely.Polygon(r) for r in outer]),
                              shapely.union_all([shapely.Polygon(r) for r in holes]))
    departure = float(shapely.distance(area, shapely.points(corners.reshape(-1, 2))).max())
    return min_distance, closest_step, crossed, departure


def test_given_paths_match_a_shapely_recheck(synthesized):
    """Perturbed candidates (a lateral sway of up to 1.5 m: nothing the synthesis made) scored as given:
    collision distance to 1 mm, line crossings exactly, drivable departure within the raster's half cell."""
    scenes, batch, rows = synthesized
    rng = np.random.default_rng(1)
    t = batch.future_time_s
    sway = rng.uniform(-1.5, 1.5, rows.shape)[..., None] * np.sin(np.pi * t / t[-1]) ** 2
    given = _given(batch, rows, dx=(0.0, sway))
    scoring = ScoringConfig(top_k_agents=64)   # every agent exactly: the minimum distance is then exact
    scores = score_trajectories(scenes, given, config=CONFIG, scoring=scoring)
    a = scores.arrays
    checked_lines, near_ties, exact_departures = 0, 0, 0
    for row in range(len(scores)):
        b, n = divmod(row, PER_SCENE)
        scene = index_scene(scenes, b)
        min_distance, closest_step, crossed, departure = _shapely_recheck(scene, given.x_m[b, n], given.y_m[b, n],
                                                                          given.heading_rad[b, n], RULES)
        assert a["collision.min_distance_m"][row] == pytest.approx(min_distance, abs=1e-3), row
        if min_distance > 0:   # in contact the distance is 0 at several steps: no single closest one
            near_ties += int(a["collision.closest_step"][row] != closest_step)
        assert bool(a["line.crossed"][row]) == crossed, row
        checked_lines += crossed
        # Exact at the raster's farthest corner-steps: to 1 mm, except a departure within the raster's half cell
        # (0.1 m; the documented error) that the raster, which counts edge cells as inside, does not see at all.
        ours = a["drivable.max_departure_m"][row]
        half_cell = 0.5 * CONFIG.map_index.drivable_resolution_m
        assert ours == pytest.approx(departure, abs=1e-3) or (departure < half_cell and ours <= departure + 1e-3), \
            (row, ours, departure)
        exact_departures += int(abs(ours - departure) < 1e-3)
        # The given poses are kept exactly (the spline passes through them).
        np.testing.assert_allclose(a["trajectory.x_m"][row], given.x_m[b, n], atol=1e-4)
    assert checked_lines >= 10
    assert near_ties <= 0.02 * len(scores)   # float32 near-ties between two steps only
    assert exact_departures >= 0.97 * len(scores)


def _single_scene(procedural_scenes):
    return stack_scenes([procedural_scenes[0][0]])


def test_standstill_then_go_keeps_its_heading(procedural_scenes):
    """1.5 s standing with centimetre jitter, then a gentle pull-away: the heading stays forward, nothing
    reverses, and the pull-away is no risk (a refit quintic creeps backwards here and flips the box)."""
    scenes = _single_scene(procedural_scenes)
    t = np.arange(1, 31) * 0.1
    rng = np.random.default_rng(0)
    x = np.where(t < 1.5, 0.0, 0.5 * 1.0 * (t - 1.5) ** 2) + rng.normal(0, 0.01, t.shape)
    y = rng.normal(0, 0.01, t.shape)
    given = GivenTrajectories(time_s=t, x_m=x[None, None], y_m=y[None, None])
    scoring = ScoringConfig(use_history=False)
    scores = score_trajectories(scenes, given, config=CONFIG, scoring=scoring)
    heading = scores.arrays["trajectory.heading_rad"][0]
    assert np.abs(heading).max() < 0.3
    assert not scores.arrays["reversing"][0]
    assert scores.arrays["feasible"][0]


def test_a_path_that_backs_up_is_reversing(procedural_scenes):
    scenes = _single_scene(procedural_scenes)
    t = np.arange(0, 31) * 0.1
    x = -0.5 * 0.8 * t ** 2     # backs up from standstill
    given = GivenTrajectories(time_s=t, x_m=x[None, None], y_m=np.zeros_like(x)[None, None])
    scores = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(use_history=False))
    assert scores.arrays["reversing"][0]
    assert not scores.arrays["feasible"][0]
    assert np.abs(scores.arrays["trajectory.heading_rad"][0]).max() < 0.1   # the car still faces forward
    assert "reverses" in scores.infeasible_reasons(0, RULES)


@pytest.mark.parametrize("dt_in", [0.05, 0.2, 0.5])
def test_resampling_from_other_grids_gives_the_same_kinematics(procedural_scenes, dt_in):
    """A smooth braking (-5 m/s2 for 1.5 s from 12 m/s) given on 0.05, 0.2 and 0.5 s grids."""
    scenes = _single_scene(procedural_scenes)

    def path(t):
        v0, a, t_brake = 12.0, -5.0, 1.5
        braking = v0 * t + 0.5 * a * t ** 2
        after = v0 * t_brake + 0.5 * a * t_brake ** 2 + (v0 + a * t_brake) * (t - t_brake)
        return np.where(t <= t_brake, braking, after)

    t = np.round(np.arange(0, 3.0 + 1e-9, dt_in), 6)
    given = GivenTrajectories(time_s=t, x_m=path(t)[None, None], y_m=np.zeros((1, 1, len(t))))
    scores = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(use_history=False))
    fine = scores.future_time_s
    np.testing.assert_allclose(scores.arrays["trajectory.x_m"][0], path(fine), atol=0.05)
    speed = scores.arrays["trajectory.speed_mps"][0]
    expected_speed = 12.0 - 5.0 * np.minimum(fine, 1.5)
    inside = (fine > 0.5) & (fine < 2.5) & (np.abs(fine - 1.5) > 0.5)   # away from the ends and the kink
    np.testing.assert_allclose(speed[inside], expected_speed[inside], atol=0.3)
    assert scores.arrays["flags"][0, RiskLabel.ABNORMAL_DECELERATION]


def test_a_shorter_horizon_is_scored_on_what_it_covers(procedural_scenes):
    scenes = _single_scene(procedural_scenes)
    t = np.arange(1, 21) * 0.1      # 2 s of a 3 s horizon
    given = GivenTrajectories(time_s=t, x_m=(8.0 * t)[None, None], y_m=np.zeros((1, 1, 20)))
    scores = score_trajectories(scenes, given, config=CONFIG)
    assert int(scores.arrays["scored_steps"][0]) == 20
    assert scores.scored_horizon_s(0) == pytest.approx(2.0)
    x = scores.arrays["trajectory.x_m"][0]
    assert np.all(x[20:] == x[19])      # held, not extrapolated


def test_bad_input_is_refused_with_its_place(procedural_scenes):
    scenes = _single_scene(procedural_scenes)
    t = np.arange(1, 31) * 0.1
    x = (8.0 * t)[None, None].copy()
    x[0, 0, 4] = np.nan
    with pytest.raises(DriveMRPError, match="x_m is not finite at scene 0, candidate 0, t=0.5 s"):
        score_trajectories(scenes, GivenTrajectories(time_s=t, x_m=x, y_m=np.zeros_like(x)), config=CONFIG)
    with pytest.raises(DriveMRPError, match="strictly increasing"):
        score_trajectories(scenes, GivenTrajectories(time_s=t[::-1], x_m=x * 0, y_m=x * 0), config=CONFIG)
    far = (100.0 + 8.0 * t)[None, None]
    with pytest.raises(DriveMRPError, match="from the ego's rear axle at t0"):
        score_trajectories(scenes, GivenTrajectories(time_s=np.r_[0.0, t], x_m=np.concatenate(
            [[[[100.0]]], far], -1), y_m=np.zeros((1, 1, 31))), config=CONFIG)


@pytest.mark.slow   # about 30 s (three batch shapes compiled): the slow job (scripts/test.sh --slow)
def test_a_scene_verdict_does_not_depend_on_its_batch(synthesized):
    """A scene whose history has a gap joins its candidates without the history; scored alone or beside
    scenes with a whole history, every value is the same."""
    import jax

    scenes, batch, rows = synthesized
    valid = np.asarray(scenes.ego.valid).copy()
    valid[1, 3] = False                                       # scene 1 loses one history step
    gapped = scenes.replace(ego=scenes.ego.replace(valid=valid))
    given = _given(batch, rows[:3], heading=False)
    together = score_trajectories(jax.tree_util.tree_map(lambda leaf: leaf[:3], gapped), given, config=CONFIG)
    for scene in (0, 1):   # one with a whole history, the gapped one
        alone = score_trajectories(jax.tree_util.tree_map(lambda leaf: leaf[scene:scene + 1], gapped),
                                   GivenTrajectories(time_s=given.time_s, x_m=given.x_m[scene:scene + 1],
                                                     y_m=given.y_m[scene:scene + 1]), config=CONFIG)
        for name in ("label", "trajectory.accel_lon_mps2", "collision.min_distance_m", "feasible"):
            np.testing.assert_array_equal(together.arrays[name][scene * PER_SCENE:(scene + 1) * PER_SCENE],
                                          alone.arrays[name], err_msg=name)
    assert together.arrays["scene_index"].tolist() == np.repeat(np.arange(3), PER_SCENE).tolist()


def test_largest_k_indices_order_as_top_k():
    """The ranking select of the exact drivable check picks what lax.top_k picks, in its order (ties: the
    lower index first), on rows with many ties and on k at or over the row length."""
    import jax

    from drivemrp.sim.scoring.kernel import _largest_k_indices

    rng = np.random.default_rng(3)
    values = rng.integers(0, 6, size=(50, 3, 30)).astype(np.float32)   # ties everywhere
    values[0, 0] = -1.0                                               # a row of equal values
    for k in (1, 8, 29):
        np.testing.assert_array_equal(np.asarray(_largest_k_indices(values, k)),
                                      np.asarray(jax.lax.top_k(values, k)[1]))
    np.testing.assert_array_equal(np.asarray(_largest_k_indices(values, 30)), np.broadcast_to(np.arange(30), values.shape))


def test_a_candidate_of_200000_poses_scores_in_linear_memory():
    """A spline's linear map is Ts x Ts (320 GB at 200,000 poses): resampling is applied to the values, so the
    host side of scoring one candidate of 200,000 poses allocates tens of MB (tracemalloc sees numpy's
    buffers), and its verdict and kinematics are those of the same path given at the rules' 0.1 s grid."""
    import tracemalloc

    from drivemrp.sim.scoring.kinematics import fine_grid_start, kinematic_maps, resample_to_grid

    dense_t = np.linspace(-2.0, 8.0, 200_001)
    x = 8.0 * dense_t + 0.4 * dense_t ** 2
    y = 0.5 * np.sin(dense_t)
    tracemalloc.start()
    start = fine_grid_start(-20, 0.1, 0.5)
    fine_t = np.arange(start, 81) * 0.1
    fine_x = resample_to_grid(dense_t, x[None], fine_t)
    maps = kinematic_maps(len(fine_t), -start, 0.1, 0.5, 3)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 100e6, peak
    assert maps.shape == (4, 81, len(fine_t)) and start == -2 * (5 // 2)
    velocity = (maps[1] @ fine_x[0])
    np.testing.assert_allclose(fine_x[0, -start:], 8.0 * fine_t[-start:] + 0.4 * fine_t[-start:] ** 2, atol=1e-6)
    np.testing.assert_allclose(velocity[5:-5], 8.0 + 0.8 * fine_t[-start:][5:-5], atol=1e-3)


@pytest.mark.parametrize("heading", [True, False])
def test_resampled_values_score_as_the_folded_spline_map(synthesized, monkeypatch, heading):
    """Few samples go through the spline's map folded into the derivative maps; many are resampled first. The
    two are the same linear operation: the same labels and kinematics to float32 rounding, with and without
    given headings, with a history before t0."""
    from drivemrp.sim.scoring import api

    scenes, batch, rows = synthesized
    given = _given(batch, rows[:6], heading=heading)
    scenes = stack_scenes([index_scene(scenes, s) for s in range(6)])
    folded = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(use_history=True))
    monkeypatch.setattr(api, "MAX_MAPPED_SAMPLES", 0)
    resampled = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(use_history=True))
    np.testing.assert_array_equal(folded.labels, resampled.labels)
    for name in ("trajectory.x_m", "trajectory.heading_rad", "trajectory.speed_mps", "trajectory.accel_lon_mps2",
                 "trajectory.jerk_lon_mps3", "feature.speed_max_mps"):
        np.testing.assert_allclose(folded.arrays[name], resampled.arrays[name], atol=2e-3, err_msg=name)


def test_saturated_prefilter_candidates_are_scored_against_every_road_user(synthesized):
    """With one road user checked exactly after the pre-filter, most candidates saturate it; those are scored
    again against all of them, so every collision value equals a run that checks every road user from the start."""
    scenes, batch, rows = synthesized
    given = _given(batch, rows)
    one = score_trajectories(scenes, given, config=CONFIG,
                             scoring=ScoringConfig(top_k_agents=1, exact_where_saturated=True))
    every = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(top_k_agents=64))
    saturated = one.arrays["collision.prefilter_saturated"]
    default = score_trajectories(scenes, given, config=CONFIG, scoring=ScoringConfig(top_k_agents=1))
    assert not ScoringConfig().exact_where_saturated
    assert (default.arrays["collision.first_collision_step"] != every.arrays["collision.first_collision_step"]).any()
    assert saturated.sum() >= 20 and not every.arrays["collision.prefilter_saturated"].any()
    for name in ("collision.any_contact", "collision.collision", "collision.first_collision_step",
                 "collision.collision_track_id", "collision.collision_class", "label", "flags"):
        np.testing.assert_array_equal(one.arrays[name], every.arrays[name], err_msg=name)
    # The nearest road user is exact where the second pass ran (elsewhere it is the nearest of those checked, and
    # nothing came within the margin).
    for name in ("collision.min_distance_m", "collision.closest_track_id"):
        np.testing.assert_array_equal(one.arrays[name][saturated], every.arrays[name][saturated], err_msg=name)
    assert (one.arrays["collision.any_contact"] & saturated).sum() >= 5     # contacts found among the nearest too
