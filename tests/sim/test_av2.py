"""The Argoverse 2 reader on the real logs of ../shared/data/real/av2 (skipped when absent)."""

import numpy as np
import pytest

from drivemrp.sim.sources.export_config import SceneExportConfig
from drivemrp.sim.scene.model import AgentType, LineType, SceneLimits, scene_from_flat
from tests.conftest import SHARED_DATA

AV2 = SHARED_DATA / "av2"
pytestmark = pytest.mark.real_data(AV2, "the Argoverse 2 logs")
LOGS = ["sensor_val_7fab2350", "sensor_adcf7d18", "scenario_mining_3b3570b4"]


@pytest.fixture(scope="module", params=LOGS)
def log_scene(request):
    from drivemrp.sim.sources.av2.log_reader import Av2Log, read_vector_map

    log = Av2Log(AV2 / request.param)
    vmap = read_vector_map(log.map_path)
    anchor = log.anchors(SceneLimits(), 1.0)[2]
    flat, meta = log.build_scene(anchor, vmap, SceneLimits(), 80.0)
    return log, anchor, scene_from_flat(flat), meta


def test_scenes_validate_and_carry_real_lane_marks(log_scene):
    log, _, scene, meta = log_scene
    scene.validate(source=str(log.folder))
    types = set(np.asarray(scene.road_map.line_type)[np.asarray(scene.road_map.line_valid)].tolist())
    assert LineType.ROAD_EDGE in types and (types & {LineType.SOLID, LineType.DASHED, LineType.DOUBLE_SOLID})
    assert meta.source == "av2" and meta.location in ("pittsburgh", "miami")
    assert np.asarray(scene.road_map.lane_centerline_valid).any(-1).sum() >= 3


def test_drivable_holes_are_cut_out_like_the_map(log_scene):
    """City blocks enclosed by roads are holes of the AV2 drivable area: packed as holes, off the road."""
    import shapely

    from drivemrp.sim.sources.av2.log_reader import read_vector_map
    from drivemrp.sim.scene.model import drivable_rings
    from drivemrp.sim.synthesis.config import SimulatorConfig

    log, anchor, scene, _ = log_scene
    outer, holes = drivable_rings(scene.road_map)
    assert outer
    if not holes:
        pytest.skip(f"no hole within the map radius of {log.folder.name}")
    packed = shapely.difference(shapely.union_all([shapely.Polygon(r) for r in outer]),
                                shapely.union_all([shapely.Polygon(r) for r in holes]))
    inside_hole = shapely.Polygon(holes[0]).representative_point()
    assert not packed.contains(inside_hole)
    # The same point in the city frame is off the map's own drivable area.
    vmap = read_vector_map(log.map_path)
    x, y, yaw = log._pose_at(np.array([log.sweeps[anchor]]))
    c, s = np.cos(yaw[0]), np.sin(yaw[0])
    city = shapely.Point(x[0] + c * inside_hole.x - s * inside_hole.y, y[0] + s * inside_hole.x + c * inside_hole.y)
    assert not vmap.drivable.contains(city)
    # The simulator's raster agrees: the point is off the drivable area.
    from drivemrp.sim.synthesis.prepare import _drivable_raster, raster_geometry

    config = SimulatorConfig()
    raster = _drivable_raster(scene.road_map, config)
    x0, y0, res = raster_geometry(config)
    col, row = int((inside_hole.x - x0) / res), int((inside_hole.y - y0) / res)
    if 0 <= row < raster.shape[0] and 0 <= col < raster.shape[1]:
        assert raster[row, col] > 0


def test_t0_agents_equal_the_annotations_in_the_ego_frame(log_scene):
    """At t0 the scene frame is the sweep's ego frame: positions must equal the raw cuboid translations."""
    log, anchor, scene, meta = log_scene
    t0 = log.sweeps[anchor]
    rows = (log.boxes["timestamp_ns"] == t0) & (log.boxes["category"] != "EGO_VEHICLE")
    raw = {str(u): (x, y) for u, x, y in zip(log.boxes["track_uuid"][rows], log.boxes["tx_m"][rows],
                                             log.boxes["ty_m"][rows], strict=True)}
    agents, now = scene.agents, scene.current_index
    checked = 0
    for slot, uuid in enumerate(meta.attributes["track_uuids"]):
        if uuid in raw and bool(agents.valid[slot, now]):
            assert float(agents.x_m[slot, now]) == pytest.approx(raw[uuid][0], abs=2e-3)
            assert float(agents.y_m[slot, now]) == pytest.approx(raw[uuid][1], abs=2e-3)
            checked += 1
    assert checked >= 10
    present = np.asarray(agents.valid).any(-1)
    assert AgentType.VEHICLE in set(np.asarray(agents.agent_type)[present].tolist())


def test_ego_motion_is_physical(log_scene):
    _, _, scene, _ = log_scene
    ego = scene.ego
    x, vx = np.asarray(ego.x_m), np.asarray(ego.vx_mps)
    speed = np.hypot(vx, np.asarray(ego.vy_mps))
    assert x[-1] == 0.0 and np.all(np.diff(x) >= -0.05)          # never reversing
    assert speed.max() < 30.0
    # Speed from the pose stream agrees with the displacement over the history.
    travelled = float(np.hypot(np.diff(x), np.diff(np.asarray(ego.y_m))).sum())
    assert travelled == pytest.approx(float(speed[:-1].mean()) * 2.0, abs=1.0 + 0.1 * travelled)


def test_camera_projects_a_vehicle_ahead_into_the_image():
    from drivemrp.render.camera_projection import PinholeCamera
    from drivemrp.sim.sources.av2.log_reader import Av2Log, read_vector_map

    log = Av2Log(AV2 / "sensor_val_7fab2350")
    flat, _ = log.build_scene(log.anchors(SceneLimits(), 1.0)[0], read_vector_map(log.map_path), SceneLimits(), 80.0)
    scene = scene_from_flat(flat)
    assert bool(scene.camera.present)
    camera = PinholeCamera.from_scene_camera(scene.camera)
    agents, now = scene.agents, scene.current_index
    ahead = (np.asarray(agents.valid)[:, now] & (np.asarray(agents.x_m)[:, now] > 5)
             & (np.abs(np.asarray(agents.y_m)[:, now]) < np.asarray(agents.x_m)[:, now] * 0.3))
    assert ahead.any()
    points = np.stack([np.asarray(agents.x_m)[ahead, now], np.asarray(agents.y_m)[ahead, now],
                       np.full(ahead.sum(), 1.0)], -1)
    pixels, front = camera.project_ego_points(points)
    assert front.all()
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < camera.width_px) & (pixels[:, 1] >= 0) & \
             (pixels[:, 1] < camera.height_px)
    assert inside.all()


def test_export_cli_writes_every_log(tmp_path, capsys):
    from drivemrp.cli import main
    from drivemrp.sim.scene.files import read_scene_shard

    assert main(["scenes", "export", "--source", "av2", "--data-root", str(AV2), "--out", str(tmp_path),
                 "--no-progress"]) == 0
    files = sorted(tmp_path.glob("*.npz"))  # 3 sensor / scenario-mining logs + 1 forecasting scenario
    assert len(files) == 4 and sum(len(read_scene_shard(f)) for f in files) >= 30
    assert "forecasting_0a1e6f0a.npz" in {f.name for f in files}
    assert "written 4" in capsys.readouterr().out


def test_bad_logs_are_named(tmp_path):
    from drivemrp.errors import DriveMRPError
    from drivemrp.sim.sources.av2.export import export_av2
    from drivemrp.sim.sources.av2.log_reader import Av2Log

    with pytest.raises(DriveMRPError, match="AV2 log folder not found"):
        Av2Log(tmp_path / "missing")
    broken = tmp_path / "root" / "log1"
    broken.mkdir(parents=True)
    (broken / "city_SE3_egovehicle.feather").write_text("not feather")
    summary = export_av2(tmp_path / "root", tmp_path / "out", SceneExportConfig(), progress=False)
    assert summary["by_status"] == {"failed": 1} and "annotations.feather" in summary["failed"][0]["error"]


def test_logged_future_continues_the_history(log_scene):
    _, _, scene, _ = log_scene
    ego = scene.ego
    assert np.asarray(ego.future_valid).all()
    future_x = np.asarray(ego.future_x_m)
    speed0 = float(np.hypot(np.asarray(ego.vx_mps)[-1], np.asarray(ego.vy_mps)[-1]))
    # The first future step is about one step of travel at the t0 speed (AV2 poses, 0.1 s).
    assert future_x[0] == pytest.approx(speed0 * 0.1, abs=0.15)
    assert np.all(np.diff(np.r_[0.0, future_x]) >= -0.05)


def test_a_log_without_its_pose_table_is_reported_and_missing_calibration_is_said(tmp_path):
    import json
    import shutil

    from drivemrp.sim.sources.av2.export import export_av2

    data = tmp_path / "data"
    shutil.copytree(AV2 / "sensor_adcf7d18", data / "no_poses")
    (data / "no_poses" / "city_SE3_egovehicle.feather").unlink()
    shutil.copytree(AV2 / "sensor_val_7fab2350", data / "no_intrinsics")
    (data / "no_intrinsics" / "calibration" / "intrinsics.feather").unlink()
    summary = export_av2(data, tmp_path / "out", SceneExportConfig(), workers=1, progress=False)
    assert summary["by_status"] == {"failed": 1, "written": 1}
    assert "city_SE3_egovehicle.feather: file not found" in summary["failed"][0]["error"]
    assert "intrinsics.feather: missing" in summary["warnings"][0]["warning"]
    logged = [json.loads(line) for line in (tmp_path / "out" / "errors.jsonl").read_text().splitlines()]
    assert {"error", "warning"} <= {key for entry in logged for key in entry}


def test_cli_exit_code_says_a_log_was_skipped(tmp_path, capsys):
    """Exit code 3 for the AV2 source as for nuPlan's: one log without its pose table is skipped and named,
    a scenario beside it is still exported."""
    import shutil

    from drivemrp.cli import main

    data = tmp_path / "data"
    shutil.copytree(AV2 / "sensor_adcf7d18", data / "no_poses")
    (data / "no_poses" / "city_SE3_egovehicle.feather").unlink()
    shutil.copytree(AV2 / "forecasting_0a1e6f0a", data / "forecasting_0a1e6f0a")
    code = main(["scenes", "export", "--source", "av2", "--data-root", str(data), "--out", str(tmp_path / "scenes"),
                 "--no-progress", "--workers", "1"])
    printed = capsys.readouterr().out
    assert code == 3, printed
    assert "log skipped: no_poses" in printed and "exit code 3" in printed
    assert list((tmp_path / "scenes").rglob("*.npz")), "the good scenario was not exported"
