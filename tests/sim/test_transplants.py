"""Transplanted twins: which donors a scene gets (state within tolerance, never its own paths, labels in turn),
and what a transplanted path is on its new scene: the donor's poses to the centimetre, another label, and that
label confirmed by an independent re-check (shapely boxes, finite-difference accelerations)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import index_scene, stack_scenes
from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.prepare import prepare_scenes
from drivemrp.sim.synthesis.transplants import SCENE_LABELS, DonorPool, score_transplants
from tests.sim.test_contrast_twins import _independent_risks


def _prepared(speeds, accels, ok=None):
    speeds = np.asarray(speeds, float)
    return SimpleNamespace(ego_speed0=speeds, ego_s_ddot0=np.asarray(accels, float),
                           ok=np.ones(len(speeds), bool) if ok is None else np.asarray(ok))


def _arrays(scene_index, labels, steps=3):
    """Kept rows as a synthesis batch holds them; row r's path is x = r + t (so rows are told apart)."""
    n = len(labels)
    return {"scene_index": np.asarray(scene_index), "label": np.asarray(labels),
            "candidate_index": np.arange(n), "intent": np.asarray(labels), "logged_future": np.zeros(n, bool),
            "trajectory.x_m": np.arange(n)[:, None] + np.arange(steps)[None, :] * 1.0,
            "trajectory.y_m": np.zeros((n, steps)), "trajectory.heading_rad": np.zeros((n, steps)),
            "trajectory.speed_mps": np.full((n, steps), 1.0)}


NR, COL, ILC = int(RiskLabel.NO_RISK), int(RiskLabel.COLLISION), int(RiskLabel.ILLEGAL_LANE_CHANGE)


def test_a_scene_takes_paths_of_other_scenes_whose_ego_starts_alike():
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=2, max_scenes=10)
    # Scene a (10 m/s): two no-risk, one collision; scene b (10.4 m/s): one lane change; c (13 m/s): one collision;
    # d (10.2 m/s but braking 2 m/s2 harder): one no-risk. An acceleration label is never a donor.
    pool.add(_arrays([0, 0, 0, 1, 2, 3, 0], [NR, NR, COL, ILC, COL, NR, int(RiskLabel.ABNORMAL_ACCELERATION)]),
             ["a", "b", "c", "d"], _prepared([10.0, 10.4, 13.0, 10.2], [0.0, 0.1, 0.0, -2.0]))
    paths, donors = pool.draw(["a", "b", "e"], _prepared([10.0, 10.4, 10.1], [0.0, 0.1, 0.0]), paths_per_scene=3,
                             speed_tolerance_mps=0.5, accel_tolerance_mps2=0.5, num_steps=3)
    # Scene a gets b's lane change only (its own paths never; c too fast; d brakes too hard).
    assert [(d.scene_id, d.label) if d else None for d in donors[0]] == [("b", ILC), None, None]
    # Scene b gets a's: the labels take turns (a no-risk, the collision, then the second no-risk).
    assert [(d.scene_id, d.candidate_index) for d in donors[1]] == [("a", 0), ("a", 2), ("a", 1)]
    np.testing.assert_array_equal(paths["x_m"][1, 1], [2.0, 3.0, 4.0])      # row 2's path, as stored
    np.testing.assert_array_equal(paths["speed_mps"][1, 1], [1.0, 1.0, 1.0])   # and its speed
    # Scene e (not in the pool) gets both scenes' paths, the nearest state first within a label.
    assert [(d.scene_id, d.label) for d in donors[2]] == [("a", NR), ("a", COL), ("b", ILC)]
    np.testing.assert_array_equal(paths["x_m"][0, 1:], 0.0)                  # padding


@pytest.mark.parametrize("speed_tolerance_mps, accel_tolerance_mps2, taken", [(0.5, 1.5, ["a"]), (1.5, 0.5, ["s"]),
                                                                           (1.5, 1.5, ["s", "a"]), (0.5, 0.5, [])])
def test_each_tolerance_bounds_its_own_quantity(speed_tolerance_mps, accel_tolerance_mps2, taken):
    """Donor s starts 1 m/s faster, donor a brakes 1 m/s2 harder: each tolerance decides its own donor (with
    the two tolerances told apart, a swapped comparison takes the wrong one)."""
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=2, max_scenes=10)
    pool.add(_arrays([0, 1], [NR, COL]), ["s", "a"], _prepared([11.0, 10.0], [0.0, -1.0]))
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), paths_per_scene=2, speed_tolerance_mps=speed_tolerance_mps,
                          accel_tolerance_mps2=accel_tolerance_mps2, num_steps=3)
    assert sorted(d.scene_id for d in donors[0] if d is not None) == sorted(taken)


def test_the_pool_holds_the_last_scenes_only_and_skips_scenes_not_prepared():
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=1, max_scenes=2)
    for k, name in enumerate("abc"):
        pool.add(_arrays([0, 0], [NR, NR]), [name], _prepared([5.0], [0.0]))
    assert [entry.scene_id for entry in pool.scenes] == ["b", "c"]
    assert [len(entry.donors) for entry in pool.scenes] == [1, 1]          # one per label and scene
    pool.add(_arrays([0], [NR]), ["d"], _prepared([5.0], [0.0], ok=[False]))
    assert [entry.scene_id for entry in pool.scenes] == ["b", "c"]
    _, donors = pool.draw(["z"], _prepared([5.0], [0.0], ok=[False]), 4, 1.0, 1.0, 3)
    assert donors == [[None] * 4]


def _pool_of(entries):
    """A pool of scenes ``(scene_id, speed, accel, labels)``, each scene's rows in the order given."""
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=4, max_scenes=10)
    for scene_id, speed, accel, labels in entries:
        pool.add(_arrays([0] * len(labels), labels), [scene_id], _prepared([speed], [accel]))
    return pool


def test_within_a_label_the_nearest_start_by_tolerance_units_comes_first():
    # a: 0.5 m/s off (0.625 of the 0.8 m/s tolerance); b: 0.3 m/s2 off (0.6 of 0.5 m/s2): b is nearer.
    pool = _pool_of([("a", 10.5, 0.0, [NR]), ("b", 10.0, 0.3, [NR])])
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), 2, 0.8, 0.5, 3)
    assert [d.scene_id for d in donors[0]] == ["b", "a"]
    # a: 1 m/s off (0.5 of 2 m/s); b: 0.3 m/s2 off (0.6 of 0.5 m/s2): a is nearer, though b is first in the pool.
    pool = _pool_of([("b", 10.0, 0.3, [NR]), ("a", 11.0, 0.0, [NR])])
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), 2, 2.0, 0.5, 3)
    assert [d.scene_id for d in donors[0]] == ["a", "b"]


def test_equally_near_donors_go_in_pool_order_then_row_order():
    pool = _pool_of([("a", 10.0, 0.0, [COL, NR, NR]), ("b", 10.0, 0.0, [NR])])
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), 4, 1.0, 1.0, 3)
    # No-risk first (label order), a's two in row order, then b's; the collision takes its turn second.
    assert [(d.scene_id, d.candidate_index) for d in donors[0]] == [("a", 1), ("a", 0), ("a", 2), ("b", 0)]


def test_a_start_exactly_at_the_tolerance_is_taken_and_zero_tolerances_take_exact_matches():
    pool = _pool_of([("s", 10.5, 0.0, [NR]), ("a", 10.0, -0.25, [COL])])
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), 2, 0.5, 0.25, 3)
    assert sorted(d.scene_id for d in donors[0]) == ["a", "s"]
    pool = _pool_of([("same", 10.0, 0.0, [NR]), ("off", 10.0, 0.1, [NR])])
    _, donors = pool.draw(["x"], _prepared([10.0], [0.0]), 2, 0.0, 0.0, 3)
    assert [d.scene_id if d else None for d in donors[0]] == ["same", None]


def test_a_scene_not_prepared_or_without_donors_does_not_stop_the_next():
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=2, max_scenes=10)
    # Scene p is not prepared, q has only an acceleration path (no donor label), r has a no-risk one.
    pool.add(_arrays([0, 1, 2], [NR, int(RiskLabel.ABNORMAL_ACCELERATION), NR]), ["p", "q", "r"],
             _prepared([10.0, 10.0, 10.0], [0.0, 0.0, 0.0], ok=[False, True, True]))
    assert [entry.scene_id for entry in pool.scenes] == ["r"]
    _, donors = pool.draw(["u", "v"], _prepared([10.0, 10.0], [0.0, 0.0], ok=[False, True]), 1, 1.0, 1.0, 3)
    assert donors[0] == [None] and [d.scene_id for d in donors[1]] == ["r"]


def test_a_donor_record_cannot_be_changed():
    import dataclasses

    pool = _pool_of([("a", 10.0, 0.0, [NR])])
    donor = pool.scenes[0].donors[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        donor.label = COL


@pytest.fixture(scope="module")
def transplanted(procedural_scenes):
    pairs = procedural_scenes[:32]
    scenes = stack_scenes([s for s, _ in pairs])
    ids = [m.scene_id for _, m in pairs]
    config = SimulatorConfig(categories=CategoryConfig(candidates_per_category=8))
    rules = RulesConfig()
    prepared = prepare_scenes(scenes, config, rules)
    batch = synthesize(scenes, config, rules, seed=3, scene_ids=ids, prepared=prepared)
    pool = DonorPool(SCENE_LABELS, per_scene_per_label=4, max_scenes=64)
    pool.add(batch.arrays, ids, prepared)
    twins, donors = score_transplants(scenes, prepared, ids, pool, config=config, rules=rules, paths_per_scene=48,
                                      speed_tolerance_mps=1.0, accel_tolerance_mps2=1.5, first_candidate_index=1000,
                                      labels=SCENE_LABELS)
    return scenes, batch, prepared, twins, donors, ids


def test_a_transplanted_path_keeps_its_poses_and_changes_its_label(transplanted):
    scenes, batch, prepared, twins, donors, ids = transplanted
    assert len(donors) >= 20, len(donors)
    speed, accel = np.asarray(prepared.ego_speed0), np.asarray(prepared.ego_s_ddot0)
    for row, donor in enumerate(donors):
        source = np.flatnonzero((np.asarray(batch.scene_ids) == donor.scene_id)
                                & (batch.arrays["candidate_index"] == donor.candidate_index))
        assert len(source) == 1
        # The poses to the centimetre, and the heading and speed as drawn (not read back from the poses, whose
        # filtered derivatives would give transplants a texture of their own: see the module docstring).
        for axis, atol in (("x_m", 1e-4), ("y_m", 1e-4), ("heading_rad", 1e-5), ("speed_mps", 1e-4)):
            np.testing.assert_allclose(twins[f"trajectory.{axis}"][row], batch.arrays[f"trajectory.{axis}"][source[0]],
                                       atol=atol, err_msg=axis)
        target = int(twins["scene_index"][row])
        assert ids[target] != donor.scene_id
        assert twins["label"][row] != donor.label and twins["label"][row] in SCENE_LABELS
        assert batch.arrays["label"][source[0]] == donor.label
        home = ids.index(donor.scene_id)
        assert abs(speed[home] - speed[target]) <= 1.0 and abs(accel[home] - accel[target]) <= 1.5
        assert twins["candidate_index"][row] >= 1000 and twins["feasible"][row]
    # Twins go both ways between the labels (a calm path that collides here, a collision path that meets nobody).
    changes = {(donor.label, int(twins["label"][row])) for row, donor in enumerate(donors)}
    assert any(new > old for old, new in changes) and any(new < old for old, new in changes), changes
    # Aimed at nobody on their new scene: no target agent, no target time.
    assert (twins["target_agent"] == -1).all() and np.isnan(twins["target_time_s"]).all()
    assert twins["target_ok"].all() and not twins["logged_future"].any()


def test_transplanted_labels_hold_under_an_independent_check(transplanted):
    """No-risk twins hit nobody and cross no illegal line; collision twins hit someone, by shapely boxes."""
    scenes, batch, _, twins, donors, _ = transplanted
    view = SimpleNamespace(arrays=twins, future_time_s=batch.future_time_s)
    checked = {RiskLabel.NO_RISK: 0, RiskLabel.COLLISION: 0}
    wrong = []
    for row in range(len(donors)):
        label = RiskLabel(int(twins["label"][row]))
        if label not in checked or checked[label] >= 15:
            continue
        checked[label] += 1
        risks = _independent_risks(index_scene(scenes, int(twins["scene_index"][row])), view, row, RulesConfig())
        wrong_no_risk = label == RiskLabel.NO_RISK and any(risks.values())
        if wrong_no_risk or label == RiskLabel.COLLISION and not risks["collision"]:
            wrong.append((row, label.name, risks))
    assert min(checked.values()) >= 3, checked
    assert not wrong, wrong[:3]
