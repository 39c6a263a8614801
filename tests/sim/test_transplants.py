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
