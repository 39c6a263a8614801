"""The no-risk contrast twins: each kind kept as no_risk is no risk by an independent re-check (shapely boxes
built by shapely.affinity, accelerations by finite differences of the stored speed), and sits in the stated
kinematic band of its risky sibling; in-lane collisions move less sideways."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import box as shapely_box

from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import LineType, drivable_rings, index_scene, stack_scenes
from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig
from drivemrp.sim.synthesis.kernel import synthesize

KINDS = ("legal_lane_change", "firm_braking", "brisk_acceleration", "near_miss")


def _footprint(x, y, heading, length, width, rear_to_centre=0.0):
    """A box built by shapely itself: centred, rotated about its centre, moved to the pose."""
    centre_x, centre_y = x + rear_to_centre * np.cos(heading), y + rear_to_centre * np.sin(heading)
    base = shapely_box(-length / 2, -width / 2, length / 2, width / 2)
    return affinity.translate(affinity.rotate(base, heading, origin=(0, 0), use_radians=True), centre_x, centre_y)


def _sustained(values, above, dt, seconds):
    """Whether ``values`` stays beyond ``above`` (a callable) for at least ``seconds``: a plain count."""
    run = best = 0
    for value in values:
        run = run + 1 if above(value) else 0
        best = max(best, run)
    return best * dt >= seconds - 1e-6


def _independent_risks(scene, batch, row, rules: RulesConfig):
    """Which rules fire for stored sample ``row``, without the kernel's geometry."""
    ego = scene.ego
    length, width, r2c = float(ego.length_m), float(ego.width_m), float(ego.rear_axle_to_center_m)
    x, y = batch.arrays["trajectory.x_m"][row], batch.arrays["trajectory.y_m"][row]
    heading, speed = batch.arrays["trajectory.heading_rad"][row], batch.arrays["trajectory.speed_mps"][row]
    t = batch.future_time_s
    dt = float(t[1] - t[0])
    feet = [_footprint(x[k], y[k], heading[k], length, width, r2c) for k in range(len(t))]
    agents, now = scene.agents, scene.current_index
    valid = np.asarray(agents.valid)
    hits = False
    for i in np.flatnonzero(valid.any(-1)):
        for k in range(len(t)):
            step = now + 1 + k
            if not valid[i, step]:
                continue
            other = _footprint(float(agents.x_m[i, step]), float(agents.y_m[i, step]),
                               float(agents.heading_rad[i, step]), float(agents.length_m[i]), float(agents.width_m[i]))
            if feet[k].distance(other) < rules.collision_margin_m:
                hits = True
    accel = np.gradient(np.r_[float(np.hypot(ego.vx_mps[-1], ego.vy_mps[-1])), speed], dt)[1:]
    harsh_up = _sustained(accel, lambda a: a > rules.max_longitudinal_accel_mps2 + 0.15, dt, rules.accel_min_duration_s)
    harsh_down = _sustained(accel, lambda a: a < rules.min_longitudinal_accel_mps2 - 0.15, dt,
                            rules.accel_min_duration_s)
    road = scene.road_map
    line_valid = np.asarray(road.line_valid)
    illegal = np.isin(np.asarray(road.line_type), [LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE])
    lines = shapely.multilinestrings([shapely.LineString([a, b]) for a, b in
                                      zip(np.asarray(road.line_start_xy_m)[line_valid & illegal],
                                          np.asarray(road.line_end_xy_m)[line_valid & illegal])])
    corners = [np.asarray(f.exterior.coords)[:4] for f in [_footprint(0, 0, 0, length, width, r2c)] + feet]
    crossed = any(shapely.LineString([corners[k][c], corners[k + 1][c]]).crosses(lines)
                  for k in range(len(corners) - 1) for c in range(4)) if not lines.is_empty else False
    outer, holes = drivable_rings(road)
    area = shapely.difference(shapely.union_all([shapely.Polygon(r) for r in outer]),
                              shapely.union_all([shapely.Polygon(r) for r in holes])) if outer else None
    departed = area is not None and any(
        max(area.exterior.distance(shapely.Point(p)) if not area.contains(shapely.Point(p)) else 0.0
            for p in np.asarray(f.exterior.coords)[:4]) > rules.drivable_tolerance_m + 0.25 for f in feet) \
        if area is not None and area.geom_type == "Polygon" else False
    return {"collision": hits, "abnormal_acceleration": harsh_up, "abnormal_deceleration": harsh_down,
            "illegal_lane_change": crossed or departed}


# Four simulator configs, four compilations: about 1.5 minutes, so the whole module is in the slow job.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def twins(procedural_scenes):
    pairs = procedural_scenes[:24]
    scenes = stack_scenes([s for s, _ in pairs])
    out = {}
    for k, kind in enumerate(KINDS):
        weights = tuple(1.0 if j == k else 0.0 for j in range(4))
        config = SimulatorConfig(categories=CategoryConfig(candidates_per_category=12, no_risk_twin_share=1.0,
                                                           no_risk_twin_weights=weights))
        out[kind] = (scenes, synthesize(scenes, config, RulesConfig(), seed=5, scene_ids=[m.scene_id for _, m in pairs]))
    return out


def _kept_no_risk(batch):
    return np.flatnonzero((batch.arrays["label"] == RiskLabel.NO_RISK) & ~batch.arrays["logged_future"])


@pytest.mark.parametrize("kind", KINDS)
def test_every_kept_twin_is_no_risk_by_an_independent_check(twins, kind):
    scenes, batch = twins[kind]
    rows = _kept_no_risk(batch)
    assert len(rows) >= 10, f"too few {kind} twins kept: {len(rows)}"
    wrong = []
    for row in rows[:40]:
        scene = index_scene(scenes, int(batch.arrays["scene_index"][row]))
        risks = _independent_risks(scene, batch, row, RulesConfig())
        if any(risks.values()):
            wrong.append((row, risks))
    assert not wrong, wrong[:3]


def test_the_twins_sit_in_the_kinematic_band_of_their_risky_siblings(twins):
    rules = RulesConfig()
    _, batch = twins["firm_braking"]
    rows = _kept_no_risk(batch)
    peak_decel = -batch.arrays["longitudinal.peak_decel_mps2"][rows]
    firm = peak_decel[peak_decel > 1.0]
    assert len(firm) >= 5 and np.median(firm) > 2.4 and (firm < -rules.min_longitudinal_accel_mps2 + 0.3).all()
    _, batch = twins["brisk_acceleration"]
    rows = _kept_no_risk(batch)
    peak_accel = batch.arrays["longitudinal.peak_accel_mps2"][rows]
    brisk = peak_accel[peak_accel > 0.8]
    assert len(brisk) >= 5 and np.median(brisk) > 1.3 and (brisk < rules.max_longitudinal_accel_mps2 + 0.3).all()
    _, batch = twins["legal_lane_change"]
    rows = _kept_no_risk(batch)
    lateral = np.abs(batch.arrays["feature.max_lateral_offset_m"][rows])
    assert np.median(lateral) > 2.3                       # past the dashed line by 0.8-2.2 m, like the illegal ones
    _, batch = twins["near_miss"]
    rows = _kept_no_risk(batch)
    clearance = batch.arrays["collision.min_distance_m"][rows]
    assert len(rows) >= 5 and np.median(clearance) < 2.5 and (clearance >= rules.collision_margin_m).all()


def test_in_lane_collisions_move_less_sideways(procedural_scenes):
    pairs = procedural_scenes[:36]
    scenes = stack_scenes([s for s, _ in pairs])
    ids = [m.scene_id for _, m in pairs]
    shares = {}
    for share in (0.0, 1.0):
        config = SimulatorConfig(categories=CategoryConfig(candidates_per_category=12, collision_in_lane_share=share))
        batch = synthesize(scenes, config, RulesConfig(), seed=5, scene_ids=ids)
        rows = np.flatnonzero(batch.arrays["label"] == RiskLabel.COLLISION)
        shares[share] = float((np.abs(batch.arrays["feature.max_lateral_offset_m"][rows]) > 1.0).mean())
    assert shares[1.0] <= shares[0.0] - 0.05, shares   # (the dataset-level share is the audit's to report)
