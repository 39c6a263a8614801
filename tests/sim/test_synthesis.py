"""Batch synthesis end to end on procedural scenes, with an independent shapely re-check of labels."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
import shapely

from drivemrp.config import load_config
from tests.shapely_footprints import footprint, footprint_corners, footprints
from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.rules.collision_class import CollisionClass
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import LineType, drivable_rings, index_scene, scene_from_flat, scene_to_flat, stack_scenes
from drivemrp.sim.synthesis.prepare import SkipReason
from drivemrp.sim.synthesis.batch_files import read_synth_batch, write_synth_batch
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.config import SimulatorConfig

CONFIG = load_config(SimulatorConfig, None, ["categories.candidates_per_category=6"])
RULES = RulesConfig()


@pytest.fixture(scope="module")
def synthesized(procedural_scenes):
    items = procedural_scenes[:200]
    scenes = stack_scenes([scene for scene, _ in items])
    ids = [meta.scene_id for _, meta in items]
    return scenes, ids, synthesize(scenes, CONFIG, RULES, seed=3, scene_ids=ids)


def test_every_label_is_synthesized_and_kept_only_when_intended(synthesized):
    _, _, batch = synthesized
    labels = batch.arrays["label"]
    assert set(labels.tolist()) == set(int(k) for k in RiskLabel)
    assert (labels == batch.arrays["intent"]).all()
    assert batch.arrays["feasible"].all()
    assert sum(batch.stats["kept"].values()) == len(batch)
    counts = np.bincount(labels, minlength=5)
    assert counts.min() >= 30, counts


def _nuplan_class(scene, row, step, corners, rear_x, rear_y, heading, ego_speed, rules) -> str:
    """nuPlan's contact class (nuplan-format.md, no_ego_at_fault_collisions) from shapely: lanes as the
    centrelines buffered to their width, the front edge as a line string."""
    from drivemrp.sim.scene.model import AgentType

    t = scene.current_index + 1 + step
    agents = scene.agents
    box = footprint(agents.x_m[row, t], agents.y_m[row, t], agents.heading_rad[row, t], agents.length_m[row],
                    agents.width_m[row])
    if ego_speed <= 0.05:
        return "stopped_ego"
    if np.hypot(agents.vx_mps[row, t], agents.vy_mps[row, t]) <= 0.05 or \
            agents.agent_type[row] == AgentType.STATIC_OBJECT:
        return "stopped_track"
    to_agent = np.array([agents.x_m[row, t] - rear_x, agents.y_m[row, t] - rear_y])
    angle = np.degrees(np.arccos(np.clip(np.dot(to_agent, [np.cos(heading), np.sin(heading)])
                                         / max(np.linalg.norm(to_agent), 1e-9), -1, 1)))
    if angle > 150:
        return "active_rear"
    if shapely.LineString([corners[0], corners[3]]).distance(box) < rules.collision_margin_m:
        return "active_front"
    road = scene.road_map
    lanes = [shapely.LineString(np.asarray(xy)[np.asarray(v)]).buffer(float(w) / 2, cap_style="flat")
             for xy, v, w in zip(road.lane_centerline_xy_m, road.lane_centerline_valid, road.lane_width_m)
             if np.asarray(v).sum() >= 2]
    points = shapely.points(corners)
    in_one_lane = any(shapely.contains(lane, points).all() for lane in lanes)
    return "active_lateral_in_lane" if in_one_lane else "active_lateral_multi_lane"


def _recheck(scene, batch, index, rules):
    """Labels from the stored trajectory with shapely and plain NumPy, independent of the kernels."""
    x, y = batch.arrays["trajectory.x_m"][index], batch.arrays["trajectory.y_m"][index]
    heading = batch.arrays["trajectory.heading_rad"][index]
    r2c = float(scene.ego.rear_axle_to_center_m)
    cx, cy = x + r2c * np.cos(heading), y + r2c * np.sin(heading)
    corners = footprint_corners(cx, cy, heading, float(scene.ego.length_m), float(scene.ego.width_m))  # (F, 4, 2)
    ego = shapely.polygons(corners)
    t0 = scene.current_index
    agents = scene.agents
    contacts = {}  # agent row -> its first contact step (nuPlan classifies each track once, at its first)
    for step in range(len(x)):
        rows = np.flatnonzero(np.asarray(agents.valid[:, t0 + 1 + step]))
        if not len(rows):
            continue
        others = footprints(agents.x_m[rows, t0 + 1 + step], agents.y_m[rows, t0 + 1 + step],
                            agents.heading_rad[rows, t0 + 1 + step], agents.length_m[rows], agents.width_m[rows])
        for row in rows[shapely.distance(ego[step], others) < rules.collision_margin_m]:
            contacts.setdefault(int(row), step)
    speed = batch.arrays["trajectory.speed_mps"][index]
    classes = {row: _nuplan_class(scene, row, step, corners[step], x[step], y[step], heading[step], speed[step],
                                  rules) for row, step in contacts.items()}
    accel = batch.arrays["trajectory.accel_lon_mps2"][index]

    def sustained(mask, samples=5):
        run = 0
        for flag in mask:
            run = run + 1 if flag else 0
            if run >= samples:
                return True
        return False

    road = scene.road_map
    illegal = {LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE}
    keep = np.asarray(road.line_valid) & np.isin(np.asarray(road.line_type), list(illegal))
    lines = shapely.linestrings(np.stack([road.line_start_xy_m[keep], road.line_end_xy_m[keep]], 1))
    start = footprint_corners(r2c, 0.0, 0.0, float(scene.ego.length_m), float(scene.ego.width_m))[None]  # t0
    paths = shapely.linestrings(np.moveaxis(np.concatenate([start, corners]), 1, 0))
    crossed = bool(shapely.intersects(paths[:, None], lines[None]).any()) if len(lines) else False
    outer, holes = drivable_rings(road)
    union = shapely.difference(shapely.union_all([shapely.Polygon(r) for r in outer]),
                                  shapely.union_all([shapely.Polygon(r) for r in holes]))
    departure = float(shapely.distance(union, shapely.points(corners.reshape(-1, 2))).max())
    return {"any_contact": bool(contacts), "classes": classes,
            "collision": any(c in rules.collision_label_classes for c in classes.values()),
            "abnormal_acceleration": sustained(accel > rules.max_longitudinal_accel_mps2),
            "abnormal_deceleration": sustained(accel < rules.min_longitudinal_accel_mps2),
            "crossed": crossed, "departure_m": departure}


def _expected_label(check) -> RiskLabel:
    """The label priority (docs/risk-rules.md), written out: collision, lane, deceleration, acceleration, none."""
    if check["collision"]:
        return RiskLabel.COLLISION
    if check["crossed"] or check["departure_m"] > RULES.drivable_tolerance_m:
        return RiskLabel.ILLEGAL_LANE_CHANGE
    if check["abnormal_deceleration"]:
        return RiskLabel.ABNORMAL_DECELERATION
    if check["abnormal_acceleration"]:
        return RiskLabel.ABNORMAL_ACCELERATION
    return RiskLabel.NO_RISK


def test_labels_agree_with_an_independent_shapely_recheck(synthesized, procedural_scenes):
    scenes, _, batch = synthesized
    rng = np.random.default_rng(0)
    agree, checked, lane_disagreements, class_checks, lateral_contacts = 0, 0, 0, 0, 0
    for index in rng.choice(len(batch), size=min(250, len(batch)), replace=False):
        scene = index_scene(scenes, int(batch.arrays["scene_index"][index]))
        check = _recheck(scene, batch, index, RULES)
        near_band = abs(check["departure_m"] - RULES.drivable_tolerance_m) < 0.2
        if near_band:
            continue  # inside the raster's documented error band
        expected = _expected_label(check)
        checked += 1
        assert check["any_contact"] == bool(batch.arrays["collision.any_contact"][index]), (index, check)
        if check["any_contact"]:
            kernel_class = CollisionClass(int(batch.arrays["collision.collision_class"][index])).name.lower()
            if kernel_class.startswith("active_lateral"):
                lateral_contacts += 1
            elif kernel_class in check["classes"].values():
                class_checks += 1
            else:
                raise AssertionError((index, kernel_class, check["classes"]))
        # The lane reading differs from buffered centrelines where lanes merge or bend (the rule reads lanes
        # from the reference, see collision_class.py): counted, not asserted per sample.
        lane_reading = {c.removeprefix("active_lateral_") for c in check["classes"].values()} & {"in_lane",
                                                                                                 "multi_lane"}
        if lane_reading and expected != batch.arrays["label"][index]:
            lane_disagreements += 1
            continue
        agree += int(expected == batch.arrays["label"][index])
        assert expected == batch.arrays["label"][index], (index, check, batch.arrays["label"][index])
    assert checked > 150 and agree + lane_disagreements == checked and lane_disagreements <= 0.05 * checked
    assert class_checks >= 20, class_checks


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_same_seed_same_arrays_and_file_round_trip(synthesized, tmp_path):
    scenes, ids, batch = synthesized
    again = synthesize(scenes, CONFIG, RULES, seed=3, scene_ids=ids)
    assert again.arrays.keys() == batch.arrays.keys()
    for key in batch.arrays:
        np.testing.assert_array_equal(again.arrays[key], batch.arrays[key], err_msg=key)
    other = synthesize(scenes, CONFIG, RULES, seed=4, scene_ids=ids)
    assert not np.array_equal(other.arrays["trajectory.x_m"][:10], batch.arrays["trajectory.x_m"][:10])
    write_synth_batch(tmp_path / "a.npz", batch)
    loaded, header = read_synth_batch(tmp_path / "a.npz")
    assert loaded.scene_ids == batch.scene_ids and header["stats"] == json.loads(json.dumps(batch.stats))
    for key in batch.arrays:
        np.testing.assert_array_equal(loaded.arrays[key], batch.arrays[key])
    write_synth_batch(tmp_path / "b.npz", again)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_a_scene_does_not_depend_on_its_batch(synthesized):
    scenes, ids, batch = synthesized
    alone = synthesize(index_scene(scenes, slice(5, 6)), CONFIG, RULES, seed=3, scene_ids=ids[5:6])
    mine = batch.arrays["scene_index"] == 5
    np.testing.assert_array_equal(alone.arrays["trajectory.x_m"], batch.arrays["trajectory.x_m"][mine])


@pytest.mark.slow   # a minute or so on the 2-core machine: the slow job (scripts/test.sh --slow)
def test_every_candidate_not_only_the_kept_ones_agrees_with_the_recheck(procedural_scenes):
    """The kernel's labels for all candidates of 30 scenes, those the job drops (label != intent, infeasible)
    included, against the shapely re-check: a rule wrong only where samples are dropped would hide from a
    check of kept samples."""
    from drivemrp.sim.synthesis.kernel import collect, run_kernel, scene_keys
    from drivemrp.sim.synthesis.prepare import prepare_scenes

    items = procedural_scenes[200:230]
    scenes = stack_scenes([scene for scene, _ in items])
    ids = [meta.scene_id for _, meta in items]
    prepared = prepare_scenes(scenes, CONFIG, RULES)
    time_s = np.asarray(scenes.time_s[0])
    out = run_kernel(prepared, scene_keys(3, ids), CONFIG, RULES, float(time_s[1] - time_s[0]), pad_to=200)
    dropped = ~(out["target_ok"] & out["feasible"] & (out["label"] == out["intent"]))
    # Every candidate through collect's bookkeeping (its filter opened): the arrays stay the kernel's own.
    everything = dict(out, target_ok=np.ones_like(out["target_ok"]), feasible=np.ones_like(out["feasible"]),
                      intent=out["label"].copy())
    batch = collect(everything, prepared, ids, time_s[scenes.current_index + 1:], margin_m=RULES.collision_margin_m)
    # All of them but those in a contact the pre-filter could not see (dropped, counted: a few per thousand).
    past = sum(v for k, v in batch.stats["dropped"].items() if k.endswith("contact past the pre-filter"))
    assert len(batch) + past == int(np.asarray(prepared.ok).sum()) * out["label"].shape[1]
    assert past <= 0.02 * len(batch)
    was_dropped = dropped[batch.arrays["scene_index"], batch.arrays["candidate_index"]]
    rng = np.random.default_rng(1)
    chosen = np.r_[rng.choice(np.flatnonzero(was_dropped), 150, replace=False),
                   rng.choice(np.flatnonzero(~was_dropped), 50, replace=False)]
    checked = lane_reading_differs = saturated = 0
    for index in chosen:
        if batch.arrays["collision.prefilter_saturated"][index]:
            saturated += 1   # the pre-filter's documented case: it says it cannot vouch for this verdict
            continue
        scene = index_scene(scenes, int(batch.arrays["scene_index"][index]))
        check = _recheck(scene, batch, index, RULES)
        if abs(check["departure_m"] - RULES.drivable_tolerance_m) < 0.2:
            continue  # inside the raster's documented error band
        expected, got = _expected_label(check), batch.arrays["label"][index]
        if expected != got and any(c.startswith("active_lateral") for c in check["classes"].values()):
            lane_reading_differs += 1   # buffered centrelines vs the reference's lanes, as in the test above
            continue
        checked += 1
        facts = (index, check, float(batch.arrays["collision.min_distance_m"][index]), was_dropped[index])
        assert check["any_contact"] == bool(batch.arrays["collision.any_contact"][index]), facts
        assert expected == got, (*facts, got)
    # Saturation is commoner among dropped candidates (harsh paths through dense traffic): 27 of these 200.
    assert checked >= 150 and lane_reading_differs <= 0.05 * len(chosen) and saturated <= 0.2 * len(chosen)


@pytest.mark.slow   # a minute or so on the 2-core machine: the slow job (scripts/test.sh --slow)
def test_jit_and_eager_give_the_same_answers(procedural_scenes):
    from drivemrp.sim.synthesis.prepare import prepare_scenes
    from drivemrp.sim.synthesis.kernel import _scene_kernel, compiled_kernel, scene_keys

    small = load_config(SimulatorConfig, None, ["categories.candidates_per_category=2"])
    scenes = stack_scenes([scene for scene, _ in procedural_scenes[:2]])
    prepared = prepare_scenes(scenes, small, RULES)
    keys = scene_keys(0, ["a", "b"])
    jitted = compiled_kernel(small, RULES, 0.1)(prepared, keys)
    with jax.disable_jit():
        eager = _scene_kernel(jax.tree_util.tree_map(lambda leaf: leaf[1], prepared), keys[1], config=small,
                              rules=RULES, dt_s=0.1)
    for key in ("label", "flags", "feasible", "trajectory.x_m", "collision.min_distance_m"):
        np.testing.assert_allclose(np.asarray(eager[key]), np.asarray(jitted[key][1]), rtol=1e-4, atol=1e-4,
                                   err_msg=key)


@pytest.mark.slow   # a minute or so on the 2-core machine: the slow job (scripts/test.sh --slow)
def test_sharded_over_two_host_devices_gives_the_same_answers(tmp_path):
    script = """
import numpy as np, jax
from drivemrp.config import load_config
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import stack_scenes
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.config import SimulatorConfig
assert len(jax.devices()) == 2
config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=4"])
items = [generate_scene(ProceduralSceneConfig(), 9, i) for i in range(5)]
scenes = stack_scenes([s for s, _ in items]); ids = [m.scene_id for _, m in items]
one = synthesize(scenes, config, RulesConfig(), seed=1, scene_ids=ids)
two = synthesize(scenes, config, RulesConfig(), seed=1, scene_ids=ids, devices=jax.devices())
assert one.arrays.keys() == two.arrays.keys()
for key in one.arrays:
    np.testing.assert_allclose(one.arrays[key], two.arrays[key], rtol=1e-5, atol=1e-5, err_msg=key)
print("same", len(one))
"""
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.startswith("same")


@pytest.mark.slow   # about 35 s (its own compilations): the slow job (scripts/test.sh --slow)
def test_bad_scenes_are_skipped_with_a_counted_reason(procedural_scenes):
    scenes = [scene for scene, _ in procedural_scenes[:5]]
    flats = [{k: v.copy() for k, v in scene_to_flat(s).items()} for s in scenes]
    flats[0]["agents.x_m"][0, 25] = np.nan                                   # NaN in a valid entry
    flats[1]["road_map.lane_centerline_valid"][...] = False                  # no lanes
    flats[2]["agents.valid"][...] = False                                    # zero agents
    lane_xy = flats[3]["road_map.lane_centerline_xy_m"]
    flats[3]["road_map.lane_centerline_valid"] &= (lane_xy[..., 0] < 10.0)   # every lane ends 10 m ahead
    batch = synthesize(stack_scenes([scene_from_flat(f) for f in flats]), CONFIG, RULES, seed=0,
                       scene_ids=[f"s{i}" for i in range(5)])
    skipped = batch.stats["scenes_skipped"]
    assert skipped == {"invalid_scene": 1, "no_ego_lane": 1, "reference_too_short": 1}
    kept_scenes = set(batch.arrays["scene_index"].tolist())
    assert kept_scenes <= {2, 4} and 4 in kept_scenes
    # The scene without agents yields no collision sample, and says why.
    no_agents = batch.arrays["scene_index"] == 2
    assert not (batch.arrays["label"][no_agents] == RiskLabel.COLLISION).any()
    assert batch.stats["dropped"]["collision: no reachable target"] >= CONFIG.categories.candidates_per_category
    assert SkipReason.OK == 0


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
@pytest.mark.parametrize("speed_mps", [0.8, 12.0])
def test_lateral_moves_are_sized_to_the_speed(procedural_scenes, speed_mps):
    """Off the lane centre, a slow ego keeps most of its offset (a car at a crawl cannot move sideways),
    a fast one returns to the centre; the curvature budget holds either way."""
    from drivemrp.sim.synthesis.prepare import prepare_scenes
    from drivemrp.sim.synthesis.kernel import run_kernel, scene_keys
    from drivemrp.sim.synthesis.targets import CATEGORY_ORDER

    config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=16",
                                                 "categories.legal_lane_change_probability=0.0",
                                                 "categories.no_risk_twin_share=0.0"])   # the comfortable motion
    prepared = prepare_scenes(stack_scenes([procedural_scenes[0][0]]), config, RULES)
    assert bool(prepared.ok[0])
    offset = 0.6
    prepared = prepared.replace(ego_s_dot0=np.full(1, speed_mps, np.float32), ego_s_ddot0=np.zeros(1, np.float32),
                                ego_d0=np.asarray(prepared.ego_d0) + offset, ego_d_dot0=np.zeros(1, np.float32))
    out = run_kernel(prepared, scene_keys(0, ["s"]), config, RULES, 0.1)
    K = 16
    no_risk = slice(CATEGORY_ORDER.index(RiskLabel.NO_RISK) * K, (CATEGORY_ORDER.index(RiskLabel.NO_RISK) + 1) * K)
    final = np.abs(out["feature.final_lateral_offset_m"][0, no_risk] + float(prepared.ego_d0[0]))  # |d| at the end
    if speed_mps < 1.0:
        assert final.min() > 0.5 * offset
    else:
        assert final.max() < 0.05
    curvature = np.abs(out["trajectory.curvature_per_m"][0, no_risk])
    speed = out["trajectory.speed_mps"][0, no_risk]
    assert curvature[speed > 0.5].max() <= 2 * config.categories.lateral_curvature_budget_per_m
    assert np.asarray(out["feasible"][0, no_risk]).all()


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_no_risk_at_a_crawl_keeps_its_heading_and_comes_to_rest_without_reversing(procedural_scenes):
    """A slow ego slightly askew to its lane: every no-risk candidate is feasible (no sideways slide, no
    reversing), drives straight along its heading, and the stopping ones stand still at the end."""
    from drivemrp.sim.synthesis.prepare import prepare_scenes
    from drivemrp.sim.synthesis.kernel import run_kernel, scene_keys
    from drivemrp.sim.synthesis.targets import CATEGORY_ORDER

    K = 32
    config = load_config(SimulatorConfig, None, ["categories.no_risk_twin_share=0.0",   # the comfortable motion
                                                 f"categories.candidates_per_category={K}",
                                                 "categories.legal_lane_change_probability=0.0",
                                                 "categories.no_risk_twin_share=0.0"])   # the comfortable motion
    prepared = prepare_scenes(stack_scenes([procedural_scenes[0][0]]), config, RULES)
    heading_offset = 0.05
    prepared = prepared.replace(ego_s_dot0=np.full(1, 0.6, np.float32), ego_s_ddot0=np.full(1, -0.4, np.float32),
                                ego_d_dot0=np.full(1, 0.6 * np.tan(heading_offset), np.float32))
    out = run_kernel(prepared, scene_keys(3, ["s"]), config, RULES, 0.1)
    rows = slice(CATEGORY_ORDER.index(RiskLabel.NO_RISK) * K, (CATEGORY_ORDER.index(RiskLabel.NO_RISK) + 1) * K)
    assert np.asarray(out["feasible"][0, rows]).all(), np.asarray(out["infeasible_reason"][0, rows])
    speed = out["trajectory.speed_mps"][0, rows]
    stopped = speed[:, -1] < 1e-3
    assert stopped.any() and (~stopped).any()          # comfortable stops and gentle pull-aways both drawn
    assert np.abs(np.diff(speed[stopped][:, -5:], axis=-1)).max() < 1e-6   # at rest, and staying there
    heading = out["trajectory.heading_rad"][0, rows]
    moving = speed > 0.05
    assert np.abs(heading[moving] - heading_offset).max() < 0.02   # straight on along its own heading


def test_the_sim_to_render_record_is_declared_and_held_to_it(procedural_scenes, tmp_path):
    import dataclasses

    from drivemrp.errors import DriveMRPError
    from drivemrp.sim.synthesis.batch_files import read_synth_batch, write_synth_batch
    from drivemrp.sim.synthesis.sample_values import SynthSample, check_sample_arrays, declared_fields

    pairs = procedural_scenes[:2]
    batch = synthesize(stack_scenes([s for s, _ in pairs]), SimulatorConfig(), RulesConfig(), seed=0,
                       scene_ids=[m.scene_id for _, m in pairs])
    assert set(batch.arrays) == set(declared_fields())
    sample = batch.sample(0)
    assert isinstance(sample, SynthSample) and isinstance(sample.collision.collision, bool)
    assert sample.label == int(batch.arrays["label"][0]) and sample.trajectory.x_m.shape == (30,)
    assert dataclasses.asdict(sample.line).keys() == {"crossed", "crossed_line_type", "first_cross_step"}
    assert batch.scene_skip_reasons is not None and len(batch.scene_skip_reasons) == 2
    broken = dict(batch.arrays)
    broken.pop("line.first_cross_step")
    broken["line.first_crossing"] = batch.arrays["line.first_cross_step"]
    with pytest.raises(DriveMRPError, match=r"missing: \['line.first_cross_step'\].*undeclared: \['line.first_crossing'\]"):
        check_sample_arrays(broken, "test")
    path = tmp_path / "synth.npz"
    write_synth_batch(path, dataclasses.replace(batch, arrays=broken))
    with pytest.raises(DriveMRPError, match="synth.npz: sample columns differ"):
        read_synth_batch(path)
