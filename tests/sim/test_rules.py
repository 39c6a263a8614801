"""Rule kernels against shapely and against hand-made profiles."""

import dataclasses
import types

import jax
import jax.numpy as jnp

import numpy as np
import pytest

from drivemrp.sim.scene.model import LineType
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.sim.rules.collision import check_collisions
from drivemrp.sim.rules.drivable_area import check_drivable_area
from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.rules.labels import label_flags, primary_label
from drivemrp.sim.rules.lane_crossing import bin_segment_table, check_line_crossings
from drivemrp.sim.rules.longitudinal import check_longitudinal, run_lengths
from drivemrp.sim.synthesis.prepare import _drivable_raster, raster_geometry
from drivemrp.sim.synthesis.config import SimulatorConfig
from tests.shapely_footprints import footprints


def _boxes(rng, shape, spread):
    return np.stack([rng.uniform(-spread, spread, shape), rng.uniform(-spread, spread, shape),
                     rng.uniform(-np.pi, np.pi, shape), rng.uniform(0.5, 10, shape), rng.uniform(0.4, 2.6, shape)],
                    -1).astype(np.float32)


@pytest.mark.parametrize("margin", [0.0, 0.3])
def test_collision_rule_agrees_with_shapely(margin):
    rng = np.random.default_rng(0)
    C, A, F = 400, 6, 5  # 12,000 box pairs
    ego, agents = _boxes(rng, (C, F), 12.0), _boxes(rng, (A, F), 12.0)
    valid = rng.uniform(size=(A, F)) > 0.1
    out = check_collisions(jnp.asarray(ego), jnp.asarray(agents), jnp.asarray(valid), margin_m=margin, top_k=A)
    ego_poly = footprints(*np.moveaxis(ego, -1, 0))
    agent_poly = footprints(*np.moveaxis(agents, -1, 0))
    distance = shapely.distance(ego_poly[:, None], agent_poly[None])          # (C, A, F)
    overlap = shapely.area(shapely.intersection(ego_poly[:, None], agent_poly[None])) > 0
    hit = ((distance < margin) | overlap) & valid[None]
    assert 0.1 < hit.any((1, 2)).mean() < 0.95
    np.testing.assert_array_equal(np.asarray(out.collision), hit.any((1, 2)))
    nearest = np.where(valid[None], distance, np.inf).min((1, 2))
    np.testing.assert_allclose(np.asarray(out.min_distance_m), nearest, atol=1e-4)
    first = np.where(hit.any((1, 2)), np.argmax(hit.any(1), -1), -1)
    np.testing.assert_array_equal(np.asarray(out.first_collision_step), first)
    # Which agent, and when: compared where the reference has one answer (no tie within float32 noise).
    per_agent = np.where(valid[None], distance, np.inf).min(-1)                 # (C, A)
    ranked = np.sort(per_agent, -1)
    unique_nearest = ranked[:, 1] - ranked[:, 0] > 1e-3
    closest = per_agent.argmin(-1)
    np.testing.assert_array_equal(np.asarray(out.closest_agent)[unique_nearest], closest[unique_nearest])
    row = np.where(valid[None], distance, np.inf)[np.arange(C), closest]          # (C, F)
    ranked_steps = np.sort(row, -1)
    unique_step = unique_nearest & (ranked_steps[:, 1] - ranked_steps[:, 0] > 1e-3)
    np.testing.assert_array_equal(np.asarray(out.closest_step)[unique_step], row.argmin(-1)[unique_step])
    hitting_at_first = hit[np.arange(C), :, np.maximum(first, 0)]                  # (C, A)
    one_hitter = (first >= 0) & (hitting_at_first.sum(-1) == 1)
    assert unique_nearest.mean() > 0.3 and unique_step.mean() > 0.3 and one_hitter.mean() > 0.1
    np.testing.assert_array_equal(np.asarray(out.collision_agent)[one_hitter],
                                  hitting_at_first.argmax(-1)[one_hitter])
    assert (np.asarray(out.collision_agent)[first < 0] == -1).all()
    # Every agent checked (top_k = A): the slots hold each agent once, with its own first contact step.
    slot_agent, slot_step = np.asarray(out.slot_agent), np.asarray(out.slot_first_step)
    assert (np.sort(slot_agent, -1) == np.arange(A)).all()
    agent_first = np.where(hit.any(-1), hit.argmax(-1), -1)                         # (C, A)
    np.testing.assert_array_equal(slot_step, np.take_along_axis(agent_first, slot_agent, -1))


def test_no_valid_agent_means_no_closest_agent():
    ego = jnp.zeros((2, 4, 5)).at[..., 3:].set(2.0)
    agents = jnp.zeros((3, 4, 5)).at[..., 3:].set(2.0)
    out = check_collisions(ego, agents, jnp.zeros((3, 4), bool), margin_m=0.3, top_k=3)
    assert np.isinf(np.asarray(out.min_distance_m)).all()
    for key in ("closest_agent", "closest_step", "first_collision_step", "collision_agent"):
        assert (np.asarray(getattr(out, key)) == -1).all(), key
    assert not np.asarray(out.collision).any() and not np.asarray(out.prefilter_saturated).any()
    assert out.prefilter_bound_m is None     # an (N, A) diagnostic, kept out of the kernels unless asked for


def _straight(frames, start_xy, step_xy, length=4.8, width=2.0, heading=0.0):
    box = np.zeros((frames, 5), np.float32)
    box[:, 0] = start_xy[0] + step_xy[0] * np.arange(frames)
    box[:, 1] = start_xy[1] + step_xy[1] * np.arange(frames)
    box[:, 2], box[:, 3], box[:, 4] = heading, length, width
    return box


@pytest.mark.parametrize("scene", ["agent_crosses_between_window_centres", "ego_passes_through_between_centres"])
def test_prefilter_never_drops_a_collision_it_does_not_flag(scene):
    """Adversarial scenes for the pre-filter with one agent checked exactly: a decoy sits close at every window
    centre, the real collider is far at the centres and meets the ego only between them. Its bound must rank it
    first (its motion between centres counted), or the candidate must be flagged as saturated."""
    frames = 24
    if scene == "agent_crosses_between_window_centres":
        ego = _straight(frames, (0.0, 0.0), (0.0, 0.0))[None]
        # Crosses the ego's box at steps 5-6 at 6 m per step along -y; far (>= 6 m) at centres 4, 12, 20.
        collider = _straight(frames, (0.0, 33.0), (0.0, -6.0), heading=np.pi / 2)
        decoy = _straight(frames, (6.0, 0.0), (0.0, 0.0))               # 1.2 m gap, never touched
    else:
        # The ego drives 2.5 m per step diagonally (x and -y); a static agent sits on its path between centres.
        ego = _straight(frames, (0.0, 0.0), (2.5, -1.0), heading=-0.3805)[None]
        collider = _straight(frames, (2.5 * 8, -8.0), (0.0, 0.0), heading=-0.3805)
        decoy = _straight(frames, (2.5 * 4 + 1.1, -4.0 + 3.2), (0.0, 0.0), heading=-0.3805)
    agents = np.stack([decoy, collider])
    valid = jnp.ones((2, frames), bool)
    full = check_collisions(jnp.asarray(ego), jnp.asarray(agents), valid, margin_m=0.3, top_k=2)
    one = check_collisions(jnp.asarray(ego), jnp.asarray(agents), valid, margin_m=0.3, top_k=1)
    assert bool(full.collision[0]) and int(full.collision_agent[0]) == 1
    assert bool(one.prefilter_saturated[0]) or (bool(one.collision[0]) and int(one.collision_agent[0]) == 1)


def test_prefilter_bound_never_exceeds_the_true_distance():
    """The pre-filter's bound is a lower bound of each agent's distance over the horizon (shapely's distance
    of the boxes at every step), on moving egos and agents: the property its exactness rests on."""
    rng = np.random.default_rng(12)
    C, A, F = 60, 25, 30
    t = np.arange(F) * 0.1
    ego = np.zeros((C, F, 5), np.float32)
    ego[..., 0] = rng.uniform(-15, 15, (C, 1)) * t
    ego[..., 1] = rng.uniform(-8, 8, (C, 1)) * t
    ego[..., 2] = rng.uniform(-np.pi, np.pi, (C, 1))
    ego[..., 3], ego[..., 4] = 5.2, 2.3
    agents = _boxes(rng, (A, 1), 30.0).repeat(F, axis=1)
    agents[..., 0] += rng.uniform(-12, 12, (A, 1)) * t
    agents[..., 1] += rng.uniform(-12, 12, (A, 1)) * t
    valid = rng.uniform(size=(A, F)) > 0.15
    out = check_collisions(jnp.asarray(ego), jnp.asarray(agents), jnp.asarray(valid), margin_m=0.3, top_k=A,
                           report_bound=True)
    distance = shapely.distance(footprints(*np.moveaxis(ego, -1, 0))[:, None],
                                footprints(*np.moveaxis(agents, -1, 0))[None])                 # (C, A, F)
    true_min = np.where(valid[None], distance, np.inf).min(-1)
    bound = np.asarray(out.prefilter_bound_m)
    assert bound.shape == (C, A)
    assert (bound <= true_min + 1e-3).all()
    assert (true_min - bound < 15).mean() > 0.5          # and not vacuous: most bounds within 15 m


@pytest.mark.parametrize("case, expected_m", [
    ("both_parked", 10.0 - np.hypot(4.0, 2.0)),
    # The agent drives +1 m per step across: nearest window centre (steps 4, 12) at (10, 4), less 4 steps of it.
    ("agent_moving", np.hypot(10.0, 4.0) - np.hypot(4.0, 2.0) - 4 * 1.0),
    # The ego drives (2, 2) per step: nearest centre at step 12, (24, 24) from an agent at (40, 0), less 4 steps.
    ("ego_moving", np.hypot(16.0, 24.0) - np.hypot(4.0, 2.0) - 4 * np.hypot(2.0, 2.0)),
    # Parked, but missing at step 7 with a stale position 700 m off: a step with an invalid end is no motion.
    ("agent_missing_once", 10.0 - np.hypot(4.0, 2.0)),
    # Missing at both window centres (4, 12), stale 700 m off there: it stands at its nearest present step,
    # one step away, and reaches one step further (parked: still no motion).
    ("agent_missing_at_every_centre", 10.0 - np.hypot(4.0, 2.0)),
    # A one-step horizon: the single centre is that step, and nothing moves.
    ("one_step", 10.0 - np.hypot(4.0, 2.0)),
])
def test_prefilter_bound_value(case, expected_m):
    """The documented bound: the distance of the centres at window centres (every 8 steps, from step 4), less
    both boxes' circumscribed radii and half a window of each one's largest step."""
    frames = 1 if case == "one_step" else 16
    steps = np.arange(frames, dtype=np.float32)
    ego = np.zeros((1, frames, 5), np.float32)
    ego[..., 3], ego[..., 4] = 4.0, 2.0
    agent = np.zeros((1, frames, 5), np.float32)
    agent[..., 3], agent[..., 4] = 4.0, 2.0
    agent[..., 0] = 10.0
    if case == "agent_moving":
        agent[0, :, 1] = steps
    if case == "ego_moving":
        ego[0, :, 0] = ego[0, :, 1] = 2.0 * steps
        agent[..., 0] = 40.0
    valid = np.ones((1, frames), bool)
    if case == "agent_missing_once":
        valid[0, 7] = False
        agent[0, 7, :2] = 500.0
    if case == "agent_missing_at_every_centre":
        valid[0, [4, 12]] = False
        agent[0, [4, 12], :2] = 500.0
    out = check_collisions(jnp.asarray(ego), jnp.asarray(agent), jnp.asarray(valid), margin_m=0.3,
                           top_k=1, report_bound=True)
    assert float(out.prefilter_bound_m[0, 0]) == pytest.approx(expected_m, abs=1e-4)


def test_only_steps_both_ego_and_agent_have_are_checked():
    """A given trajectory shorter than the horizon marks its steps (``ego_valid``); an agent's absent steps keep
    stale positions. A contact counts only where both are present: an agent stale on top of the ego at a step it
    is absent, or an ego held past its end onto a parked agent, is no collision."""
    frames = 10
    ego = _straight(frames, (0.0, 0.0), (1.0, 0.0))[None]                 # 1 m per step along +x
    parked = _straight(frames, (8.0, 0.0), (0.0, 0.0))                     # the ego reaches it from step 4
    ghost = _straight(frames, (0.0, 30.0), (0.0, 0.0))
    ghost[2, :2] = ego[0, 2, :2]                                           # stale, on the ego, at its absent step
    agents = jnp.asarray(np.stack([parked, ghost]))
    ego_valid = jnp.asarray(np.arange(frames)[None] < 3)                    # the given trajectory: steps 0-2
    agent_valid = np.ones((2, frames), bool)
    agent_valid[1, 2] = False
    out = check_collisions(jnp.asarray(ego), agents, jnp.asarray(agent_valid), margin_m=0.3, top_k=2,
                           ego_valid=ego_valid)
    assert not bool(out.collision[0])
    # min distance over the steps both have: the parked agent at step 2, 8 - 2 - 4.8 m (two 4.8 m boxes).
    assert float(out.min_distance_m[0]) == pytest.approx(8.0 - 2.0 - 4.8, abs=1e-4)
    assert int(out.closest_agent[0]) == 0 and int(out.closest_step[0]) == 2
    # The whole horizon given: within the 0.3 m margin of the parked agent at step 3 (8 - 3 - 4.8 = 0.2 m).
    whole = check_collisions(jnp.asarray(ego), agents, jnp.asarray(agent_valid), margin_m=0.3, top_k=2)
    assert bool(whole.collision[0]) and int(whole.collision_agent[0]) == 0
    assert int(whole.first_collision_step[0]) == 3


def test_saturation_counts_the_agents_that_might_touch():
    """Agents sweeping past 1 m beside a parked ego at 5 m per step might touch as far as the bound can tell,
    and never do; an agent parked 6 m away cannot. With k checked exactly, the flag is up once k or more
    might and none did."""
    frames = 16
    ego = jnp.asarray(_straight(frames, (0.0, 0.0), (0.0, 0.0))[None])
    sweepers = [_straight(frames, (-40.0 + 5 * i, 3.0 + 0.1 * i), (5.0, 0.0)) for i in range(3)]
    parked = [_straight(frames, (0.0, -8.0 - i), (0.0, 0.0)) for i in range(2)]

    def saturated(agents, k):
        out = check_collisions(ego, jnp.asarray(np.stack(agents)), jnp.ones((len(agents), frames), bool),
                               margin_m=0.3, top_k=k)
        assert not bool(out.collision[0])
        return bool(out.prefilter_saturated[0])

    assert saturated(sweepers[:2] + parked, 2)          # two might, two checked: cannot vouch
    assert saturated(sweepers + parked, 2)              # three might
    assert not saturated(sweepers[:1] + parked, 2)      # one might, two checked: vouched for
    assert not saturated(parked, 1)


def test_collision_prefilter_keeps_the_answer():
    """With 4 of 40 agents checked exactly, verdicts match checking all of them, except where the
    pre-filter says it was saturated (the documented, rare, case)."""
    rng = np.random.default_rng(1)
    C, A, F = 300, 40, 30
    t = np.arange(F) * 0.1
    ego = np.zeros((C, F, 5), np.float32)
    ego[..., 0] = rng.uniform(5, 15, (C, 1)) * t
    ego[..., 1] = rng.uniform(-2, 2, (C, 1)) * t
    ego[..., 3], ego[..., 4] = 5.2, 2.3
    agents = _boxes(rng, (A, 1), 40.0).repeat(F, axis=1)
    agents[..., 0] += rng.uniform(-10, 10, (A, 1)) * t
    valid = np.ones((A, F), bool)
    full = check_collisions(jnp.asarray(ego), jnp.asarray(agents), jnp.asarray(valid), margin_m=0.3, top_k=A)
    few = check_collisions(jnp.asarray(ego), jnp.asarray(agents), jnp.asarray(valid), margin_m=0.3, top_k=4)
    assert 0.2 < np.asarray(full.collision).mean() < 0.9
    saturated = np.asarray(few.prefilter_saturated)
    assert saturated.mean() < 0.5  # conservative: most saturated candidates still get the right verdict
    for key in ("collision", "first_collision_step"):
        differ = np.asarray(getattr(few, key)) != np.asarray(getattr(full, key))
        assert not (differ & ~saturated).any(), key
        assert differ.mean() < 0.02, key


def test_touching_is_not_a_collision_without_margin():
    ego = jnp.asarray([[[0.0, 0.0, 0.0, 4.0, 2.0]]])
    agent = jnp.asarray([[[4.0, 0.0, 0.0, 4.0, 2.0]]])
    valid = jnp.ones((1, 1), bool)
    assert not bool(check_collisions(ego, agent, valid, margin_m=0.0, top_k=1).collision[0])
    assert bool(check_collisions(ego, agent, valid, margin_m=0.01, top_k=1).collision[0])


@pytest.mark.parametrize("gap_m, contact", [(0.29, True), (0.2999, True), (0.3, False), (0.31, False)])
def test_contact_margin_just_under_on_and_over(gap_m, contact):
    """A box 0.3 m away is not in contact: the rule is distance < margin (nuPlan's collision is an overlap;
    the margin adds a strict band around it)."""
    ego = jnp.asarray([[[0.0, 0.0, 0.0, 4.0, 2.0]]])
    agent = jnp.asarray([[[4.0 + gap_m, 0.0, 0.0, 4.0, 2.0]]], jnp.float32)
    out = check_collisions(ego, agent, jnp.ones((1, 1), bool), margin_m=0.3, top_k=1)
    assert bool(out.collision[0]) == contact
    assert float(out.min_distance_m[0]) == pytest.approx(gap_m, abs=1e-5)


def _profile(values, total=30):
    accel = np.zeros((1, total), np.float32)
    accel[0, 3:3 + len(values)] = values
    return jnp.asarray(accel)


@pytest.mark.parametrize("values, expect_accel, expect_decel", [
    ([2.39] * 20, False, False),      # just under for 2 s
    ([2.41] * 5, True, False),        # just over for exactly 0.5 s
    ([2.41] * 4, False, False),       # over, but 0.4 s only
    ([2.41] * 4 + [2.0] + [2.41] * 4, False, False),  # two short runs are not one long one
    ([-4.04] * 20, False, False),
    ([-4.06] * 5, False, True),
    ([-4.06] * 4, False, False),
    ([-9.0] * 6, False, True),
    ([2.40] * 20, False, False),      # exactly on the bound for 2 s: strict, as nuPlan's (a > 2.40)
    ([-4.05] * 20, False, False),     # exactly on the lower bound: strict (a < -4.05)
])
def test_longitudinal_rules_on_hand_made_profiles(values, expect_accel, expect_decel):
    out = check_longitudinal(_profile(values), dt_s=0.1, max_accel_mps2=2.40, min_accel_mps2=-4.05,
                             min_duration_s=0.5)
    assert bool(out.abnormal_acceleration[0]) == expect_accel
    assert bool(out.abnormal_deceleration[0]) == expect_decel
    if expect_accel:
        assert int(out.accel_start_step[0]) == 3
        assert float(out.accel_over_s[0]) == pytest.approx(0.1 * len(values))


@pytest.mark.parametrize("dt_s, run_samples, fires", [
    (0.1, 5, True), (0.1, 4, False),      # 0.5 s and 0.4 s at 0.1 s
    (0.2, 2, False), (0.2, 3, True),      # 0.4 s is short of 0.5 s; 0.6 s is not
    (0.5, 1, True), (0.25, 2, True), (0.25, 1, False), (0.05, 9, False), (0.05, 10, True),
])
def test_sustained_duration_is_never_shorter_than_promised(dt_s, run_samples, fires):
    """On any grid a run fires only when it lasts at least min_duration_s (rounding half down at 0.2 s
    let a 0.4 s run fire the 0.5 s rule)."""
    out = check_longitudinal(_profile([-6.0] * run_samples), dt_s=dt_s, max_accel_mps2=2.40, min_accel_mps2=-4.05,
                             min_duration_s=0.5)
    assert bool(out.abnormal_deceleration[0]) == fires
    assert float(out.decel_over_s[0]) == pytest.approx(run_samples * dt_s)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=1, max_size=70), min_size=1, max_size=4).filter(
    lambda rows: len({len(r) for r in rows}) == 1))
def test_run_lengths_by_doubling_equal_a_plain_count(rows):
    """Any length (powers of two and not), runs at the start, the end, everywhere or nowhere."""
    mask = np.asarray(rows, bool)
    expected = np.array([_plain_runs(flags) for flags in mask])
    np.testing.assert_array_equal(np.asarray(run_lengths(jnp.asarray(mask))), expected)


def _plain_runs(flags):
    runs, run = [], 0
    for flag in flags:
        run = run + 1 if flag else 0
        runs.append(run)
    return runs


def test_run_lengths_on_one_row_and_on_a_batch_of_batches():
    """The last axis is time whatever the rank: one row (F,), and (2, 3, F)."""
    row = np.array([1, 1, 0, 1, 1, 1, 0, 0, 1], bool)
    np.testing.assert_array_equal(np.asarray(run_lengths(jnp.asarray(row))), _plain_runs(row))
    rng = np.random.default_rng(4)
    cube = rng.uniform(size=(2, 3, 11)) < 0.6
    expected = np.array([[_plain_runs(r) for r in plane] for plane in cube])
    np.testing.assert_array_equal(np.asarray(run_lengths(jnp.asarray(cube))), expected)


def test_longitudinal_values_on_a_batch_of_batches_equal_each_row_alone():
    """Every output over (2, 3, F) at once equals the rule on each row: the time axis is the last one."""
    rng = np.random.default_rng(6)
    accel = rng.uniform(-6.5, 4.5, (2, 3, 12)).astype(np.float32)
    accel[0, 1] = 0.0
    kwargs = dict(dt_s=0.1, max_accel_mps2=2.40, min_accel_mps2=-4.05, min_duration_s=0.3)
    batched = check_longitudinal(jnp.asarray(accel), **kwargs)
    for index in np.ndindex(2, 3):
        alone = check_longitudinal(jnp.asarray(accel[index][None]), **kwargs)
        for key, value in dataclasses.asdict(alone).items():
            np.testing.assert_array_equal(np.asarray(getattr(batched, key))[index], np.asarray(value)[0], err_msg=key)
    quiet = check_longitudinal(jnp.asarray(accel[0, 1][None]), **kwargs)
    assert int(quiet.accel_start_step[0]) == -1 and int(quiet.decel_start_step[0]) == -1


def test_start_steps_durations_and_peaks_are_exact():
    accel = np.zeros((1, 20), np.float32)
    accel[0, 2:9] = 3.0          # 0.7 s over, from step 2
    accel[0, 11:17] = -5.0       # 0.6 s under, from step 11
    accel[0, 5] = 3.5
    accel[0, 13] = -7.25
    out = check_longitudinal(jnp.asarray(accel), dt_s=0.1, max_accel_mps2=2.40, min_accel_mps2=-4.05,
                             min_duration_s=0.5)
    assert int(out.accel_start_step[0]) == 2 and int(out.decel_start_step[0]) == 11
    assert float(out.accel_over_s[0]) == pytest.approx(0.7) and float(out.decel_over_s[0]) == pytest.approx(0.6)
    assert float(out.peak_accel_mps2[0]) == 3.5 and float(out.peak_decel_mps2[0]) == -7.25


def test_a_zero_duration_fires_on_one_sample_and_never_on_none():
    kwargs = dict(dt_s=0.1, max_accel_mps2=2.40, min_accel_mps2=-4.05, min_duration_s=0.0)
    one = check_longitudinal(_profile([2.5]), **kwargs)
    assert bool(one.abnormal_acceleration[0]) and int(one.accel_start_step[0]) == 3
    none = check_longitudinal(_profile([1.0]), **kwargs)
    assert not bool(none.abnormal_acceleration[0]) and not bool(none.abnormal_deceleration[0])
    assert int(none.accel_start_step[0]) == -1


@pytest.mark.parametrize("batch", [(), (3,), (3, 4)])
def test_longitudinal_rule_vmaps_over_any_batch(batch):
    rng = np.random.default_rng(2)
    accel = jnp.asarray(rng.uniform(-6, 4, batch + (7, 30)), jnp.float32)

    def rule(a):
        return check_longitudinal(a, dt_s=0.1, max_accel_mps2=2.4, min_accel_mps2=-4.05, min_duration_s=0.5)

    fn = rule
    for _ in batch:
        fn = jax.vmap(fn)
    batched = fn(accel)
    flat = rule(accel.reshape(-1, 30))
    for key in dataclasses.asdict(batched):
        np.testing.assert_array_equal(np.asarray(getattr(batched, key)).reshape(-1),
                                      np.asarray(getattr(flat, key)).reshape(-1))
    jitted = jax.jit(fn)(accel)
    for key in dataclasses.asdict(batched):
        np.testing.assert_array_equal(np.asarray(getattr(jitted, key)), np.asarray(getattr(batched, key)))


def test_line_crossing_agrees_with_shapely_on_random_polylines():
    rng = np.random.default_rng(3)
    C, F, S = 200, 10, 40
    start = rng.uniform(-20, 20, (C, 1, 4, 2))
    steps = rng.normal(0, 1.5, (C, F, 4, 2))
    corners = np.concatenate([start, start + np.cumsum(steps, axis=1)], axis=1).astype(np.float32)  # (C, F+1, 4, 2)
    seg_start = rng.uniform(-25, 25, (S, 2)).astype(np.float32)
    seg_end = (seg_start + rng.normal(0, 6, (S, 2))).astype(np.float32)
    seg_type = rng.integers(1, 5, S).astype(np.int32)
    bins = np.arange(S, dtype=np.int32)[None]                 # one bin holding every segment
    table, kinds = bin_segment_table(seg_start, seg_end, seg_type, bins)
    out = check_line_crossings(jnp.asarray(corners), jnp.zeros((C, F + 1)), jnp.asarray(table), jnp.asarray(kinds),
                               bin_m=1000.0)
    lines = shapely.linestrings(np.stack([seg_start, seg_end], 1))
    paths = shapely.linestrings(np.moveaxis(corners, 2, 1).reshape(C * 4, F + 1, 2))
    hits = shapely.intersects(paths[:, None], lines[None]).reshape(C, 4, S).any((1, 2))
    assert 0.2 < hits.mean() < 0.98
    np.testing.assert_array_equal(np.asarray(out.crossed), hits)


def _star(rng, centre, count=12):
    angle = np.sort(rng.uniform(0, 2 * np.pi, count))
    radius = rng.uniform(8, 30, count)
    return centre + np.stack([radius * np.cos(angle), radius * np.sin(angle)], -1)


@pytest.mark.parametrize("with_hole", [False, True])
def test_drivable_area_agrees_with_shapely_outside_the_raster_band(with_hole):
    rng = np.random.default_rng(4)
    config = SimulatorConfig()
    if with_hole:  # a road area around an island: the island is a hole cut out of the outline
        polygons = [np.array([[5.0, -30.0], [100.0, -30.0], [100.0, 30.0], [5.0, 30.0]]),
                    _star(rng, np.array([50.0, 0.0]))]
        hole = np.array([False, True, False, False])
    else:
        polygons = [_star(rng, np.array([30.0, 0.0])), _star(rng, np.array([70.0, 10.0]))]
        hole = np.zeros(4, bool)
    G, V = 4, 16
    xy = np.zeros((G, V, 2), np.float32)
    valid = np.zeros((G, V), bool)
    for g, polygon in enumerate(polygons):
        xy[g, :len(polygon)], valid[g, :len(polygon)] = polygon, True
    raster = _drivable_raster(types.SimpleNamespace(drivable_xy_m=xy, drivable_valid=valid, drivable_is_hole=hole),
                              config)
    points = np.stack([rng.uniform(-10, 110, 20000), rng.uniform(-40, 40, 20000)], -1).astype(np.float32)
    x0, y0, resolution = raster_geometry(config)
    corners = points.reshape(-1, 1, 1, 2)
    out = check_drivable_area(jnp.asarray(raster), jnp.asarray(corners), origin_xy=(x0, y0), resolution_m=resolution,
                              tolerance_m=0.3)
    if with_hole:
        union = shapely.difference(shapely.Polygon(polygons[0]), shapely.Polygon(polygons[1]))
    else:
        union = shapely.union_all([shapely.Polygon(p) for p in polygons])
    distance = shapely.distance(union, shapely.points(points))
    ours = np.asarray(out.max_departure_m)
    band = resolution  # documented raster error: about half a cell, tested at one cell
    clear = np.abs(distance - 0.3) > band
    assert clear.mean() > 0.9 and (distance > 0.3).mean() > 0.2
    np.testing.assert_array_equal(ours[clear] > 0.3, distance[clear] > 0.3)
    # The flag is the tolerance's verdict (not any departure): a corner 0.1-0.2 m out is not departed.
    np.testing.assert_array_equal(np.asarray(out.departed)[clear], distance[clear] > 0.3)
    near = distance < 2.0  # where the value decides a label; farther out every reading is a departure
    np.testing.assert_allclose(ours[near], distance[near], atol=band)


def _ring_edges(rings):
    """Boundary edges (E, 4) of closed rings (each (V, 2), first vertex not repeated)."""
    edges = [np.concatenate([ring, np.roll(ring, -1, 0)], 1) for ring in rings]
    return np.concatenate(edges).astype(np.float32)


@pytest.mark.parametrize("with_hole", [False, True])
def test_drivable_exact_distance_agrees_with_shapely(with_hole):
    """The scoring kernel's exact distance (boundary edges, even-odd inside) against shapely's distance to the
    same polygon, including points in an island (a hole: outside) and on the ray through a vertex."""
    from drivemrp.sim.rules.drivable_area import exact_distance_outside

    rng = np.random.default_rng(9)
    outer = np.array([[0.0, -20.0], [60.0, -20.0], [80.0, 0.0], [60.0, 20.0], [0.0, 20.0]])
    rings = [outer]
    area = shapely.Polygon(outer)
    if with_hole:
        centre = np.array([35.0, 0.0])
        island = centre + 0.5 * (_star(rng, centre) - centre)      # 4-15 m: wholly inside the outline
        # and a roundabout's island: a circle of 240 edges 0.2 m long (short edges, as real maps have)
        angle = np.linspace(0, 2 * np.pi, 240, endpoint=False)
        circle = np.array([12.0, -8.0]) + 7.5 * np.stack([np.cos(angle), np.sin(angle)], -1)
        rings += [island, circle]
        area = shapely.difference(area, shapely.union_all([shapely.Polygon(island), shapely.Polygon(circle)]))
    points = np.stack([rng.uniform(-15, 95, 6000), rng.uniform(-35, 35, 6000)], -1).astype(np.float32)
    points[:50, 1] = 0.0                       # on the ray from the vertex (80, 0): counted once
    points[50:100, 1] = 20.0                   # on the height of two vertices and a horizontal edge
    # Padding as prepare.py pads: zero-length edges at FAR_EDGE_M, never near and never crossed.
    from drivemrp.sim.synthesis.prepare import FAR_EDGE_M

    edges = np.concatenate([_ring_edges(rings), np.full((3, 4), FAR_EDGE_M, np.float32)])
    got = np.asarray(exact_distance_outside(jnp.asarray(edges), jnp.asarray(points)))
    want = shapely.distance(area, shapely.points(points.astype(np.float64)))
    inside = want == 0
    assert 0.2 < inside.mean() < 0.8
    np.testing.assert_array_equal(got[~np.isclose(want, 0, atol=1e-4)] > 0, True)
    np.testing.assert_array_equal(got[inside & ~np.isclose(shapely.distance(area.boundary, shapely.points(points)), 0,
                                                           atol=1e-4)], 0.0)
    np.testing.assert_allclose(got, want, atol=2e-3)
    # Any leading shape: (N, F, 4, 2) corners at once equal the flat points.
    corners = points[:96].reshape(4, 6, 4, 2)
    np.testing.assert_array_equal(np.asarray(exact_distance_outside(jnp.asarray(edges),
                                                                    jnp.asarray(corners))).reshape(-1), got[:96])


def test_drivable_raster_lookup_is_bilinear_to_the_window_edges():
    """The lookup on a raster of known values (cell (row i, col j) = 10 i + j, centres at (j + 0.5, i + 0.5) m):
    bilinear between centres, exact on the outermost centres, and 1000 m (far outside) beyond them."""
    from drivemrp.sim.rules.drivable_area import distance_outside

    height, width = 4, 5
    raster = jnp.asarray(10.0 * np.arange(height)[:, None] + np.arange(width)[None, :], jnp.float32)
    points = np.array([[1.5, 2.5], [1.75, 2.5], [2.0, 3.0], [0.5, 0.5], [4.5, 3.5], [4.5, 0.5], [0.5, 3.5],
                       [3.25, 0.75], [0.49, 1.0], [4.51, 1.0], [1.0, 0.49], [1.0, 3.51], [-3.0, -3.0]], np.float32)
    want = [21.0, 21.25, 26.5, 0.0, 34.0, 4.0, 30.0, 5.25, 1e3, 1e3, 1e3, 1e3, 1e3]
    got = distance_outside(raster, jnp.asarray(points), origin_xy=(0.0, 0.0), resolution_m=1.0)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-5)
    # Any leading shape, and another origin and resolution: the same cells.
    shifted = distance_outside(raster, jnp.asarray(points[:8] * 0.5 + np.float32([10.0, -4.0])).reshape(2, 2, 2, 2),
                               origin_xy=(10.0, -4.0), resolution_m=0.5)
    np.testing.assert_allclose(np.asarray(shifted).reshape(-1), want[:8], atol=1e-5)


def test_drivable_first_departure_step_and_per_step_distances():
    """A footprint leaving a 10 m x 10 m square: out by more than the tolerance from step 3 on; the values per
    step are the farthest corner's."""
    config = SimulatorConfig()
    square = np.zeros((1, 16, 2), np.float32)
    square[0, :4] = [[0.0, -5.0], [10.0, -5.0], [10.0, 5.0], [0.0, 5.0]]
    valid = np.zeros((1, 16), bool)
    valid[0, :4] = True
    raster = _drivable_raster(types.SimpleNamespace(drivable_xy_m=square, drivable_valid=valid,
                                                    drivable_is_hole=np.zeros(1, bool)), config)
    x0, y0, resolution = raster_geometry(config)
    # One candidate, 6 steps, a 2 x 1 m box whose front moves +x: 9, 9.9, 10.2, 10.6, 11, 12 m.
    fronts = np.array([9.0, 9.9, 10.2, 10.6, 11.0, 12.0], np.float32)
    corners = np.zeros((1, 6, 4, 2), np.float32)
    corners[0, :, :, 0] = fronts[:, None] - np.array([0.0, 2.0, 2.0, 0.0])
    corners[0, :, :, 1] = np.array([0.5, 0.5, -0.5, -0.5])
    out = check_drivable_area(jnp.asarray(raster), jnp.asarray(corners), origin_xy=(x0, y0), resolution_m=resolution,
                              tolerance_m=0.3)
    # Within one cell (the raster's documented error is about half a cell; it reads a little short here).
    np.testing.assert_allclose(np.asarray(out.step_departure_m)[0], np.maximum(fronts - 10.0, 0.0),
                               atol=resolution)
    assert int(out.first_departure_step[0]) == 3 and bool(out.departed[0])
    assert float(out.max_departure_m[0]) == pytest.approx(2.0, abs=resolution)
    inside = check_drivable_area(jnp.asarray(raster), jnp.asarray(corners[:, :2]), origin_xy=(x0, y0),
                                 resolution_m=resolution, tolerance_m=0.3)
    assert int(inside.first_departure_step[0]) == -1 and not bool(inside.departed[0])


def test_primary_label_follows_the_priority():
    flags = label_flags(jnp.array([True, False, False, False, False]), jnp.array([True, True, False, False, False]),
                        jnp.array([True, True, True, False, False]), jnp.array([True, True, True, True, False]))
    labels = np.asarray(primary_label(flags))
    assert labels.tolist() == [RiskLabel.COLLISION, RiskLabel.ILLEGAL_LANE_CHANGE, RiskLabel.ABNORMAL_DECELERATION,
                               RiskLabel.ABNORMAL_ACCELERATION, RiskLabel.NO_RISK]
    assert np.asarray(flags)[4].tolist() == [True, False, False, False, False]


def test_every_flag_combination_labels_by_the_written_priority():
    """All 16 combinations of the four rule flags, in JAX (label_flags, primary_label) and in plain Python
    (primary_from_flags), against the documented order (docs/risk-rules.md) written out here."""
    import itertools

    from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER, primary_from_flags

    order = ["collision", "illegal_lane_change", "abnormal_deceleration", "abnormal_acceleration"]
    combos = list(itertools.product([False, True], repeat=4))
    columns = [jnp.asarray([c[i] for c in combos]) for i in range(4)]
    flags = np.asarray(label_flags(*columns))
    labels = np.asarray(primary_label(jnp.asarray(flags)))
    for row, combo in enumerate(combos):
        expected = next((name for name, on in zip(order, combo) if on), "no_risk")
        assert LABELS_IN_ORDER[labels[row]] == expected
        assert primary_from_flags(dict(zip(order, combo))) == expected
        assert flags[row, RiskLabel.NO_RISK] == (not any(combo))
        for name, on in zip(order, combo):
            assert flags[row, RiskLabel[name.upper()]] == on
    assert LABELS_IN_ORDER == ("no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration",
                               "illegal_lane_change")
    assert all(LABEL_WORDS[name] == name.replace("_", " ") for name in LABELS_IN_ORDER)


def test_flags_and_labels_keep_a_scenes_by_candidates_batch_shape():
    """The kernel labels (scenes, candidates) batches: the 16 flag combinations as a (4, 4) batch and as 16
    rows give the same flags and labels, element by element, and the label batch keeps the (4, 4) shape."""
    import itertools

    combos = np.array(list(itertools.product([False, True], repeat=4)))          # (16, 4)
    flat_flags = np.asarray(label_flags(*[jnp.asarray(combos[:, i]) for i in range(4)]))
    grid_flags = np.asarray(label_flags(*[jnp.asarray(combos[:, i].reshape(4, 4)) for i in range(4)]))
    assert grid_flags.shape == (4, 4, 5)
    np.testing.assert_array_equal(grid_flags.reshape(16, 5), flat_flags)
    grid_labels = np.asarray(primary_label(jnp.asarray(grid_flags)))
    assert grid_labels.shape == (4, 4)
    np.testing.assert_array_equal(grid_labels.reshape(16), np.asarray(primary_label(jnp.asarray(flat_flags))))
    # A (2, 3) batch with nothing set: no_risk everywhere, in the batch's own shape.
    none = jnp.zeros((2, 3), bool)
    nothing = primary_label(label_flags(none, none, none, none))
    assert nothing.shape == (2, 3) and not np.asarray(nothing).any()


def test_line_crossing_reports_the_first_step_and_the_type_of_the_line_crossed():
    """One corner path crossing a dashed line between steps 2 and 3 and a solid one between 5 and 6: the first
    crossing ends at step 3 (indices count t0 as 0) and its type is the dashed line's, not the solid's."""
    corners = np.zeros((1, 8, 4, 2), np.float32)
    corners[0, :, :, 0] = np.arange(8, dtype=np.float32)[:, None] * 1.0 + np.array([0.0, 0.1, 0.2, 0.3])
    corners[0, :, :, 1] = np.array([0.0, 0.5, 1.0, 1.5])
    seg_start = np.array([[2.5, -5.0], [5.5, -5.0]], np.float32)
    seg_end = np.array([[2.5, 5.0], [5.5, 5.0]], np.float32)
    seg_type = np.array([LineType.DASHED, LineType.SOLID], np.int32)
    table, kinds = bin_segment_table(seg_start, seg_end, seg_type, np.array([[1, 0]], np.int32))  # solid first
    out = check_line_crossings(jnp.asarray(corners), jnp.zeros((1, 8)), jnp.asarray(table), jnp.asarray(kinds),
                               bin_m=1000.0)
    assert bool(out.crossed[0])
    # The leading corner (x + 0.3) passes x = 2.5 between t = 2 (2.3) and t = 3 (3.3): the crossing ends at 3.
    assert int(out.first_cross_step[0]) == 3
    assert int(out.crossed_line_type[0]) == int(LineType.DASHED)


@pytest.mark.parametrize("bins, line_x, expect", [
    ([[0, -1, -1], [1, -1, -1]], (2.5, 5.5), (True, 3, LineType.DASHED)),    # each line in the bin the ego is in
    ([[-1, -1, -1], [1, -1, -1]], (2.5, 5.5), (True, 6, LineType.SOLID)),    # bin 0 empty: the solid, in bin 1
    ([[1, -1, -1], [0, -1, -1]], (2.5, 5.5), (False, -1, -1)),               # each line where the ego is not
    ([[-1, -1, -1], [-1, -1, 1]], (2.5, 6.5), (True, 7, LineType.SOLID)),    # the last step, the third slot
])
def test_line_crossing_reads_the_bin_of_each_step(bins, line_x, expect):
    """Corners move +1 m per step from x = 0 to 7; the rear axle's arc length is x and bins are 4 m long, so
    steps starting at x 0-3 read bin 0 and those at 4-6 read bin 1. Only the listed segments count."""
    corners = np.zeros((1, 8, 4, 2), np.float32)
    corners[0, :, :, 0] = np.arange(8, dtype=np.float32)[:, None]
    corners[0, :, :, 1] = np.array([0.0, 0.5, 1.0, 1.5])
    seg_start = np.array([[line_x[0], -5.0], [line_x[1], -5.0]], np.float32)
    seg_end = np.array([[line_x[0], 5.0], [line_x[1], 5.0]], np.float32)
    seg_type = np.array([LineType.DASHED, LineType.SOLID], np.int32)
    table, kinds = bin_segment_table(seg_start, seg_end, seg_type, np.array(bins, np.int32))
    ego_s = jnp.asarray(np.arange(8, dtype=np.float32)[None])
    out = check_line_crossings(jnp.asarray(corners), ego_s, jnp.asarray(table), jnp.asarray(kinds), bin_m=4.0)
    assert (bool(out.crossed[0]), int(out.first_cross_step[0]), int(out.crossed_line_type[0])) == \
        (expect[0], expect[1], int(expect[2]))
    # Beyond the last bin the last bin is read (the arc length clipped, not wrapped).
    far = check_line_crossings(jnp.asarray(corners), ego_s + 100.0, jnp.asarray(table), jnp.asarray(kinds),
                               bin_m=4.0)
    in_last_bin = [seg for seg in bins[-1] if seg >= 0]
    assert bool(far.crossed[0]) == bool(in_last_bin)
    # Behind the reference's start (negative arc length) the first bin is read, not wrapped to the last.
    behind = check_line_crossings(jnp.asarray(corners), ego_s - 100.0, jnp.asarray(table), jnp.asarray(kinds),
                                  bin_m=4.0)
    in_first_bin = [seg for seg in bins[0] if seg >= 0]
    assert bool(behind.crossed[0]) == bool(in_first_bin)


def test_empty_slots_never_cross_and_tables_mark_them():
    table, kinds = bin_segment_table(np.zeros((1, 2), np.float32), np.ones((1, 2), np.float32),
                                     np.array([2], np.int32), np.array([[0, -1, -1]], np.int32))
    assert kinds.tolist() == [[2, -1, -1]]
    np.testing.assert_array_equal(table[0, 0], [0, 0, 1, 1])
    assert (table[0, 1:] >= 1e5).all()
