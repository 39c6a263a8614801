"""nuPlan export end to end on a fixture log DB + GeoPackage map with known ground truth."""

import json
import pickle
import sqlite3

import numpy as np
import pytest

from drivemrp.errors import DriveMRPError
from drivemrp.sim.sources.nuplan.calibration import CalibrationPickleError, load_calibration_blob
from drivemrp.sim.sources.export_config import SceneExportConfig
from drivemrp.sim.sources.nuplan.export_job import export_nuplan
from drivemrp.sim.scene.model import AgentType, LineType, TrafficLightState
from drivemrp.sim.scene.files import read_scene_shard
from drivemrp.sim.sources.nuplan import fixture_writer as fx

pytest.importorskip("pyogrio")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("nuplan")
    data_root, maps_root = fx.write_dataset(root)
    summary = export_nuplan(data_root, maps_root, root / "scenes", SceneExportConfig(), workers=1, progress=False)
    shard = read_scene_shard(root / "scenes" / f"{fx.LOG_NAME}.npz")
    return root, summary, shard


def _scene_at(shard, seconds: float):
    target = fx.T0_US + int(seconds * 1e6)
    index = next(i for i, m in enumerate(shard.metas) if m.timestamp_us == target)
    return shard.scene(index)


def test_anchors_every_second_with_history_and_future(exported):
    _, summary, shard = exported
    # 20 s of sweeps, 2 s of history and 3 s of future: anchors at 2, 3, ..., 16 s.
    assert summary["scenes"] == len(shard) == 15 and summary["by_status"] == {"written": 1}
    assert [m.timestamp_us for m in shard.metas] == [fx.T0_US + k * 1_000_000 for k in range(2, 17)]
    meta = shard.metas[3]
    assert meta.source == "nuplan" and meta.log_name == fx.LOG_NAME and meta.location == "las_vegas"
    assert meta.scenario_type == "following_lane_with_lead"       # the tag on the sweep at 5 s
    assert meta.attributes["lanes_ego_direction"] == 2 and meta.attributes["speed_limit_mps"] == 15.6
    # The mission goal of the scene holding the 5 s sweep is the ego pose at sweep 250 (12.5 s): 75 m ahead.
    assert meta.attributes["mission_goal_ego"] == pytest.approx([75.0, 0.0, 0.0], abs=1e-2)


def test_ego_history_in_the_ego_frame_at_t0(exported):
    _, _, shard = exported
    scene, _ = _scene_at(shard, 8.0)
    ego = scene.ego
    t = np.asarray(scene.time_s)[:21]
    assert np.allclose(np.asarray(ego.x_m), fx.EGO_SPEED * t, atol=1e-3)     # driving straight ahead at 10 m/s
    assert np.allclose(np.asarray(ego.y_m), 0.0, atol=1e-3) and np.allclose(np.asarray(ego.heading_rad), 0.0,
                                                                            atol=1e-6)
    assert np.allclose(np.asarray(ego.vx_mps), fx.EGO_SPEED) and np.asarray(ego.valid).all()
    assert float(ego.rear_axle_to_center_m) == pytest.approx(1.461) and float(ego.length_m) == pytest.approx(5.176)


def test_agents_positions_futures_types_and_missing_steps(exported):
    _, _, shard = exported
    scene, meta = _scene_at(shard, 8.0)
    agents = scene.agents
    types = np.asarray(agents.agent_type)
    lead = int(np.flatnonzero(types == AgentType.VEHICLE)[0])
    t = np.asarray(scene.time_s)
    # The lead's box centre relative to the ego's t0 rear axle: gap + its motion minus the ego's (t0 frame fixed).
    expected = fx.lead_s(8.0 + t) - (fx.EGO_START_S + fx.EGO_SPEED * 8.0)
    valid = np.asarray(agents.valid)[lead]
    assert np.allclose(np.asarray(agents.x_m)[lead][valid], expected[valid], atol=1e-3)
    assert np.allclose(np.asarray(agents.y_m)[lead][valid], 0.0, atol=1e-3)
    assert np.allclose(np.asarray(agents.vx_mps)[lead][valid], fx.LEAD_SPEED, atol=1e-6)
    assert np.allclose(np.asarray(agents.heading_rad)[lead][valid], 0.0, atol=1e-6)
    assert valid.all()                                     # 8 s: no missing sweeps in [6 s, 11 s]
    scene5, _ = _scene_at(shard, 5.0)
    lead5 = int(np.flatnonzero(np.asarray(scene5.agents.agent_type) == AgentType.VEHICLE)[0])
    missing = ~np.asarray(scene5.agents.valid)[lead5]
    # Sweeps 100-109 (5.0-5.45 s) are missing: grid steps at 5.0 ... 5.4 s are invalid, never invented.
    assert np.flatnonzero(missing).tolist() == [20, 21, 22, 23, 24]
    assert set(types[np.asarray(agents.valid).any(-1)].tolist()) == {AgentType.VEHICLE, AgentType.PEDESTRIAN,
                                                                      AgentType.STATIC_OBJECT}
    assert len(meta.attributes["track_tokens"]) == 3


def test_map_lines_lanes_crosswalk_and_drivable_area(exported):
    _, _, shard = exported
    scene, _ = _scene_at(shard, 8.0)                          # ego at s = 100 m: the crosswalk 50 m ahead
    road = scene.road_map
    valid = np.asarray(road.line_valid)
    starts, types = np.asarray(road.line_start_xy_m)[valid], np.asarray(road.line_type)[valid]
    ends = np.asarray(road.line_end_xy_m)[valid]
    beside_ego = (np.minimum(starts[:, 0], ends[:, 0]) <= 0) & (np.maximum(starts[:, 0], ends[:, 0]) >= 0)
    for line_type, y in ((LineType.DASHED, fx.LANE_WIDTH / 2), (LineType.SOLID, -fx.LANE_WIDTH / 2),
                         (LineType.SOLID, 1.5 * fx.LANE_WIDTH)):
        mine = (types == line_type) & (np.abs(starts[:, 1] - y) < 1e-2)
        assert np.any(mine & beside_ego), (line_type, y)
        # The map's 31-vertex straight lines are simplified: the segments reach the 80 m map radius both ways.
        reach = np.concatenate([starts[mine, 0], ends[mine, 0]])
        assert reach.min() < -79 and reach.max() > 79 and mine.sum() <= 2, (line_type, y)
    assert np.any(types == LineType.ROAD_EDGE)
    lanes = np.asarray(road.lane_centerline_valid).any(-1)
    assert lanes.sum() == 2
    ego_lane = np.asarray(road.lane_centerline_xy_m)[0]
    assert np.allclose(ego_lane[:, 1], 0.0, atol=1e-2) and np.all(np.diff(ego_lane[:, 0]) > 0)   # driving direction
    assert np.asarray(road.lane_speed_limit_mps)[0] == pytest.approx(15.6)
    crosswalk = np.asarray(road.crosswalk_xy_m)[0][np.asarray(road.crosswalk_valid)[0]]
    assert len(crosswalk) == 4 and crosswalk[:, 0].min() == pytest.approx(48.0, abs=0.05)
    assert np.asarray(road.drivable_valid)[0].sum() >= 4


def test_lane_connector_carries_its_traffic_light(exported):
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap
    from drivemrp.sim.scene.model import SceneLimits, empty_scene

    root, _, _ = exported
    nmap = NuPlanMap(root / "maps" / "us-nv-las-vegas-strip" / "9.15.1915" / "map.gpkg",
                     {0: LineType.DASHED, 2: LineType.SOLID})
    flat = empty_scene(SceneLimits())
    facts = nmap.scene_map(fx.road_point(305.0), fx.HEADING, SceneLimits(), 60.0, {10: "red"}, flat)
    assert facts["in_intersection"]
    lanes = flat["road_map.lane_centerline_valid"].any(-1)
    lights = flat["road_map.lane_traffic_light"][lanes].tolist()
    # lanes 1, 2, 3 and the connector; the connector and lane 1, which approaches it, show its red
    assert lights.count(TrafficLightState.RED) == 2 and lanes.sum() == 4
    virtual = flat["road_map.line_type"][flat["road_map.line_valid"]] == LineType.VIRTUAL
    assert virtual.any()                                     # boundary_type_fid 3 (unknown) -> virtual


def test_stop_polygons_become_stop_lines_across_the_lane(exported):
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap
    from drivemrp.sim.scene.model import SceneLimits, empty_scene

    root, _, _ = exported
    nmap = NuPlanMap(root / "maps" / "us-nv-las-vegas-strip" / "9.15.1915" / "map.gpkg",
                     {0: LineType.DASHED, 2: LineType.SOLID})
    flat = empty_scene(SceneLimits())
    nmap.scene_map(fx.road_point(280.0), fx.HEADING, SceneLimits(), 60.0, {}, flat)
    stop = flat["road_map.line_valid"] & (flat["road_map.line_type"] == LineType.STOP_LINE)
    assert stop.sum() == 1                 # the fixture's stop polygon spans s = 297..299 across lane 1
    start, end = flat["road_map.line_start_xy_m"][stop][0], flat["road_map.line_end_xy_m"][stop][0]
    assert start[0] == pytest.approx(18.0, abs=0.05) and end[0] == pytest.approx(18.0, abs=0.05)
    assert sorted([start[1], end[1]]) == pytest.approx([-fx.LANE_WIDTH / 2, fx.LANE_WIDTH / 2], abs=0.05)


def test_camera_calibration_and_image(exported):
    root, _, shard = exported
    scene, meta = _scene_at(shard, 8.0)
    camera = scene.camera
    assert bool(camera.present) and np.asarray(camera.image_size_px).tolist() == [1920, 1080]
    assert np.allclose(np.asarray(camera.intrinsics), fx.INTRINSICS)
    assert np.allclose(np.asarray(camera.distortion), fx.DISTORTION)
    # A point 10 m ahead on the ground: 8.3 m in front of the camera, 1.5 m below it (y down).
    point = np.asarray(camera.camera_from_ego) @ np.array([10.0, 0.0, 0.0, 1.0])
    assert np.allclose(point[:3], [0.0, 1.5, 8.3], atol=1e-5)
    image = root / "data" / "nuplan-v1.1" / "sensor_blobs" / meta.camera_image_path
    assert image.is_file() and "CAM_F0" in meta.camera_image_path
    manifest = json.loads((root / "scenes" / "manifest.json").read_text())
    assert manifest["image_root"].endswith("sensor_blobs")


def test_rerun_keeps_finished_logs(exported):
    root, _, _ = exported
    summary = export_nuplan(root / "data", root / "maps", root / "scenes", SceneExportConfig(), workers=1,
                            progress=False)
    assert summary["by_status"] == {"kept": 1}


def test_calibration_unpickler_refuses_other_classes():
    class Evil:
        def __reduce__(self):
            import os

            return (os.system, ("echo pwned",))

    with pytest.raises(CalibrationPickleError, match="refused class posix.system|refused class os.system"):
        load_calibration_blob(pickle.dumps(Evil()), "camera.intrinsic")
    assert np.allclose(load_calibration_blob(pickle.dumps(np.eye(3)), "x"), np.eye(3))


def _broken_copy(tmp_path, mutate):
    data_root, maps_root = fx.write_dataset(tmp_path)
    db = data_root / "nuplan-v1.1" / "splits" / "mini" / f"{fx.LOG_NAME}.db"
    connection = sqlite3.connect(db)
    mutate(connection)
    connection.commit()
    connection.close()
    return data_root, maps_root


@pytest.mark.parametrize("mutate, message", [
    (lambda c: c.execute("DROP TABLE scenario_tag"), "table 'scenario_tag' is missing"),
    (lambda c: c.execute("ALTER TABLE image DROP COLUMN filename_jpg"), "table 'image' lacks column(s) filename_jpg"),
    (lambda c: c.execute("DELETE FROM lidar_pc"), "empty log"),
    (lambda c: c.execute("UPDATE ego_pose SET x = NULL WHERE rowid = 5"), "ego_pose.x is NaN"),
    (lambda c: c.execute("UPDATE camera SET intrinsic = ?", (pickle.dumps(print),)), "refused class"),
    (lambda c: c.execute("UPDATE lidar_pc SET ego_pose_token = ? WHERE rowid = 7", (b"12345678",)),
     "ego_pose_token 3132333435363738 is an unknown token"),
    (lambda c: c.execute("DELETE FROM track WHERE rowid = 1"), "lidar_box.track_token"),
])
def test_a_bad_log_is_logged_and_skipped(tmp_path, mutate, message):
    data_root, maps_root = _broken_copy(tmp_path, mutate)
    summary = export_nuplan(data_root, maps_root, tmp_path / "scenes", SceneExportConfig(), workers=1,
                            progress=False)
    assert summary["by_status"] == {"failed": 1}
    error = json.loads((tmp_path / "scenes" / "errors.jsonl").read_text().splitlines()[0])
    assert message in error["error"] and fx.LOG_NAME in error["error"]


def test_not_sqlite_missing_layer_and_bad_crs_are_named(tmp_path):
    from drivemrp.sim.sources.nuplan.log_db import LogDB
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap

    fake = tmp_path / "fake.db"
    fake.write_text("not a database")
    with pytest.raises(DriveMRPError, match="not an SQLite file"):
        LogDB(fake)
    path = fx.write_map(tmp_path / "a", skip_layers=("boundaries",))
    with pytest.raises(DriveMRPError, match="boundaries"):
        NuPlanMap(path, {})
    path = fx.write_map(tmp_path / "b", projected_crs="EPSG:999999")
    with pytest.raises(DriveMRPError, match="projectedCoordSystem 'EPSG:999999'"):
        NuPlanMap(path, {})
    with pytest.raises(DriveMRPError, match="data root not found"):
        export_nuplan(tmp_path / "none", tmp_path / "a", tmp_path / "out", SceneExportConfig(), progress=False)


def test_cli_exit_code_says_something_was_skipped(tmp_path, capsys):
    from drivemrp.cli import main

    data_root, maps_root = _broken_copy(tmp_path, lambda c: c.execute("DELETE FROM lidar_pc"))
    code = main(["scenes", "export", "--source", "nuplan", "--data-root", str(data_root), "--maps-root",
                 str(maps_root), "--out", str(tmp_path / "scenes"), "--no-progress"])
    assert code == 3 and "log skipped" in capsys.readouterr().out


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_logged_future_is_stored_and_becomes_the_first_no_risk_candidate(exported):
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.model import stack_scenes
    from drivemrp.sim.synthesis.prepare import prepare_scenes
    from drivemrp.sim.synthesis.kernel import synthesize
    from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig

    _, _, shard = exported
    scene, meta = _scene_at(shard, 2.0)
    ego = scene.ego
    t = np.asarray(scene.time_s)[21:]
    assert np.asarray(ego.future_valid).all()
    assert np.allclose(np.asarray(ego.future_x_m), fx.EGO_SPEED * t, atol=1e-3)
    assert np.allclose(np.asarray(ego.future_y_m), 0.0, atol=1e-3)
    config = SimulatorConfig(categories=CategoryConfig(candidates_per_category=4))
    rules = RulesConfig()
    prepared = prepare_scenes(stack_scenes([scene]), config, rules)
    assert bool(prepared.logged_ok[0])
    batch = synthesize(stack_scenes([scene]), config, rules, seed=0, scene_ids=[meta.scene_id])
    rows = np.flatnonzero(batch.arrays["logged_future"])
    assert len(rows) == 1 and batch.arrays["candidate_index"][rows[0]] == 0   # the first no_risk slot only
    row = rows[0]
    # The drive exactly as logged (no refit): every pose, 10 m/s, in the lane, no risk.
    np.testing.assert_allclose(batch.arrays["trajectory.x_m"][row], np.asarray(ego.future_x_m), atol=1e-4)
    assert batch.arrays["trajectory.speed_mps"][row][5:-5] == pytest.approx(fx.EGO_SPEED, abs=0.05)
    assert batch.arrays["label"][row] == 0
    assert batch.stats["logged_verdicts"] == [{"scene_id": meta.scene_id, "label": "no_risk", "flags": [],
                                               "feasible": True, "infeasible": []}]
    assert batch.stats["logged_future"] == {"scored": 1, "kept": 1, "infeasible": 0, "label no_risk": 1}


def test_version_1_scene_files_still_read_with_no_logged_future(exported, tmp_path):
    import io
    import zipfile

    from drivemrp.sim.scene.files import HEADER_KEY

    root, _, _ = exported
    source = root / "scenes" / f"{fx.LOG_NAME}.npz"
    with np.load(source, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files if not name.startswith("ego.future_")}
    header = json.loads(arrays[HEADER_KEY].tobytes().decode())
    header["schema_version"] = 1
    arrays[HEADER_KEY] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    old = tmp_path / "old.npz"
    old.write_bytes(buffer.getvalue())
    assert zipfile.is_zipfile(old)
    shard = read_scene_shard(old)
    assert len(shard) == 15 and not np.asarray(shard.scenes.ego.future_valid).any()
    assert np.asarray(shard.scenes.ego.future_x_m).shape == (15, 30)


def test_rerun_with_another_config_or_a_changed_log_is_refused_naming_it(exported, tmp_path):
    import dataclasses
    import shutil

    from drivemrp.errors import DriveMRPError

    root, _, _ = exported
    with pytest.raises(DriveMRPError, match=r"made by another export \(differs in: config.anchor_every_s\)"):
        export_nuplan(root / "data", root / "maps", root / "scenes", dataclasses.replace(SceneExportConfig(),
                      anchor_every_s=0.5), workers=1, progress=False)
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    out = tmp_path / "scenes"
    export_nuplan(data, root / "maps", out, SceneExportConfig(), workers=1, progress=False)
    db = next(data.rglob("*.db"))
    with db.open("ab") as handle:
        handle.write(b"\0" * 4096)      # the log was replaced by a longer one
    with pytest.raises(DriveMRPError, match=r"differs in: inputs\."):
        export_nuplan(data, root / "maps", out, SceneExportConfig(), workers=1, progress=False)


def test_a_sweep_with_several_tags_is_kept_by_any_of_them_and_a_gpkg_map_version_is_read(tmp_path):
    import dataclasses

    data_root, maps_root = fx.write_dataset(tmp_path)
    db = next(data_root.rglob("*.db"))
    with sqlite3.connect(db) as connection:
        # A second, alphabetically larger tag on the tagged sweep; the map version with its file suffix.
        connection.execute("INSERT INTO scenario_tag VALUES (?,?,?,?)",
                           (fx.token(10, 1), fx.token(7, 100), "stationary_in_traffic", None))
        connection.execute("UPDATE log SET map_version = map_version || '.gpkg'")
    config = dataclasses.replace(SceneExportConfig(), scenario_types=("following_lane_with_lead",))
    summary = export_nuplan(data_root, maps_root, tmp_path / "scenes", config, workers=1, progress=False)
    assert summary["by_status"] == {"written": 1} and summary["scenes"] == 1
    (meta,) = read_scene_shard(tmp_path / "scenes" / f"{fx.LOG_NAME}.npz").metas
    assert meta.scenario_type == "following_lane_with_lead"
    assert meta.attributes["scenario_tags"] == ["following_lane_with_lead", "stationary_in_traffic"]


def _map(root, **kwargs):
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap

    return NuPlanMap(root / "maps" / "us-nv-las-vegas-strip" / "9.15.1915" / "map.gpkg",
                     {0: LineType.DASHED, 2: LineType.SOLID}, **kwargs)


def test_the_approach_lane_shows_the_light_ahead_and_the_caption_says_it(exported):
    from drivemrp.render.captions import describe_scene
    from drivemrp.render.sample_record import scene_facts

    root, _, shard = exported
    scene, meta = _scene_at(shard, 8.0)          # on lane 1, before the connector with the red light
    road = scene.road_map
    points, valid = np.asarray(road.lane_centerline_xy_m), np.asarray(road.lane_centerline_valid)
    ego_lane = int(np.argmin(np.where(valid, np.hypot(points[..., 0], points[..., 1]), np.inf).min(-1)))
    assert TrafficLightState(int(road.lane_traffic_light[ego_lane])) == TrafficLightState.RED
    facts = scene_facts(scene, meta)
    assert facts["traffic_light"] == "red"
    import random

    assert "red" in describe_scene(facts, random.Random(0))


def test_connector_width_comes_from_its_polygon(exported, monkeypatch):
    from drivemrp.sim.sources.nuplan import map_layers

    root, _, _ = exported
    monkeypatch.setattr(map_layers, "FALLBACK_CONNECTOR_WIDTH_M", 9.0)
    vector = _map(root).vector
    connector = [k for k, key in enumerate(vector.lane_light_key) if key == 10 and vector.lane_group[k] < 0]
    assert connector and vector.lane_width_m[connector[0]] == pytest.approx(fx.LANE_WIDTH, abs=0.05)


def test_only_the_configured_stop_polygon_types_become_stop_lines(exported):
    root, _, _ = exported
    kept = _map(root).vector.boundary_types == LineType.STOP_LINE
    dropped = _map(root, stop_line_types=("stop_sign",)).vector.boundary_types == LineType.STOP_LINE
    assert kept.sum() == 1 and dropped.sum() == 0      # the fixture's stop polygon is a traffic-light stop (2)
