"""The CommonRoad scene source: the reader against commonroad-io's own objects on the shared NGSIM scenarios
(../shared/data/real/commonroad; skipped when absent, failed under CI=true), every enum member of the library
mapped, and a hand-written scenario whose ego crosses a solid or a dashed marking, labelled as the rules say."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tests.conftest import SHARED_DATA

commonroad = pytest.importorskip("commonroad", reason="commonroad-io is not installed (scripts/setup_env.sh)")

COMMONROAD = SHARED_DATA / "commonroad"
SHARED_FILES = ["USA_Lanker-1_3_T-1", "USA_Peach-4_8_T-1", "USA_US101-4_1_T-1", "USA_US101-5_1_T-1"]


def _library_scenario(path):
    from commonroad.common.reader.file_reader_xml import XMLFileReader

    scenario, _ = XMLFileReader(str(path)).open()
    return scenario


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def test_every_member_of_the_library_enums_is_mapped():
    from commonroad.scenario.lanelet import LaneletType, LineMarking
    from commonroad.scenario.obstacle import ObstacleType

    from drivemrp.sim.sources.commonroad import type_mapping

    assert {m.name for m in LineMarking} == set(type_mapping.LINE_MARKING_TYPES)
    assert {m.name for m in ObstacleType} == set(type_mapping.OBSTACLE_AGENT_TYPES)
    kinds = (type_mapping.LANE_TYPES + type_mapping.DRIVABLE_ONLY_TYPES + type_mapping.CROSSWALK_TYPES
             + type_mapping.OFF_ROAD_TYPES)
    assert sorted(kinds) == sorted(m.name for m in LaneletType)   # each type in exactly one group


def _expected_line_types():
    """How each marking must read, written out here (not taken from the module under test)."""
    from drivemrp.sim.scene.model import LineType

    return {"DASHED": LineType.DASHED, "BROAD_DASHED": LineType.DASHED, "DASHED_DASHED": LineType.DASHED,
            "SOLID": LineType.SOLID, "BROAD_SOLID": LineType.SOLID, "SOLID_SOLID": LineType.DOUBLE_SOLID,
            "SOLID_DASHED": LineType.SOLID, "DASHED_SOLID": LineType.SOLID, "CURB": LineType.ROAD_EDGE,
            "LOWERED_CURB": LineType.ROAD_EDGE, "UNKNOWN": LineType.VIRTUAL, "NO_MARKING": LineType.VIRTUAL}


def test_line_markings_read_as_the_rules_need():
    from drivemrp.sim.scene.model import LineType
    from drivemrp.sim.sources.commonroad.type_mapping import line_type, stricter

    expected = _expected_line_types()
    for name, kind in expected.items():
        assert line_type(name, has_neighbour=True, in_intersection=False) == kind, name
        assert line_type(name, has_neighbour=True, in_intersection=True) == kind, name
        assert line_type(name, has_neighbour=False, in_intersection=False) == LineType.ROAD_EDGE, name
        assert line_type(name, has_neighbour=False, in_intersection=True) == kind, name
    assert stricter(LineType.DASHED, LineType.SOLID) == LineType.SOLID
    assert stricter(LineType.ROAD_EDGE, LineType.DOUBLE_SOLID) == LineType.ROAD_EDGE
    assert stricter(LineType.VIRTUAL, LineType.DASHED) == LineType.DASHED


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from drivemrp.sim.sources.commonroad.export import export_commonroad
    from drivemrp.sim.sources.export_config import SceneExportConfig

    out = tmp_path_factory.mktemp("commonroad") / "scenes"
    config = dataclasses.replace(SceneExportConfig(), commonroad_ego="all")
    summary = export_commonroad(COMMONROAD, out, config, workers=1, progress=False)
    return out, summary


@pytest.mark.real_data(COMMONROAD, "the CommonRoad scenarios")
def test_all_four_shared_files_export_valid_scenes(exported):
    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard

    out, summary = exported
    assert summary["by_status"] == {"written": 4} and not summary["skipped_scenes"] and not summary["failed"]
    files = list_scene_files(out)
    assert sorted(p.stem for p in files) == SHARED_FILES
    for path in files:
        shard = read_scene_shard(path)          # validates every scene
        assert len(shard.metas) > 0 and not shard.skipped
        assert {m.source for m in shard.metas} == {"commonroad"}


@pytest.mark.real_data(COMMONROAD, "the CommonRoad scenarios")
def test_agents_and_ego_match_the_library_reading_of_the_same_file(exported):
    """Positions, headings and types of every agent at every valid step, and the ego's logged future, put back
    in the scenario's frame, against commonroad-io's own obstacles (occupancy centres, state orientations)."""
    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard
    from drivemrp.sim.scene.model import AgentType

    out, _ = exported
    checked_agents = checked_ego = 0
    for path in list_scene_files(out):
        scenario = _library_scenario(COMMONROAD / f"{path.stem}.xml")
        obstacles = {str(o.obstacle_id): o for o in scenario.dynamic_obstacles}
        shard = read_scene_shard(path)
        for index, meta in enumerate(shard.metas[::7]):
            scene, _ = shard.scene(index * 7)
            pose = meta.attributes["ego_pose_global"]
            c, s = np.cos(pose["heading_rad"]), np.sin(pose["heading_rad"])
            to_world = lambda x, y: (pose["x_m"] + c * x - s * y, pose["y_m"] + s * x + c * y)  # noqa: E731
            anchor = int(meta.scene_token.split(":")[1])
            history = int(np.asarray(scene.ego.valid).shape[-1]) - 1
            agents = scene.agents
            for slot, obstacle_id in enumerate(meta.attributes["track_uuids"]):
                obstacle = obstacles[obstacle_id]
                assert int(np.asarray(agents.agent_type)[slot]) == AgentType.VEHICLE   # all NGSIM cars
                assert np.isclose(float(np.asarray(agents.length_m)[slot]), obstacle.obstacle_shape.length)
                assert np.isclose(float(np.asarray(agents.width_m)[slot]), obstacle.obstacle_shape.width)
                for step in np.flatnonzero(np.asarray(agents.valid)[slot]):
                    t = anchor + int(step) - history
                    occupancy = obstacle.occupancy_at_time(t)
                    x, y = to_world(float(np.asarray(agents.x_m)[slot, step]), float(np.asarray(agents.y_m)[slot, step]))
                    assert np.hypot(x - occupancy.rect_center.x, y - occupancy.rect_center.y) < 1e-3
                    heading = float(np.asarray(agents.heading_rad)[slot, step]) + pose["heading_rad"]
                    assert abs(_wrap(heading - obstacle.state_at_time(t).orientation)) < 1e-4
                    checked_agents += 1
            ego = obstacles[meta.attributes["ego_obstacle_id"]]
            back = scene.ego.rear_axle_to_center_m
            assert np.asarray(scene.ego.future_valid).all()
            for step in range(np.asarray(scene.ego.future_x_m).shape[-1]):
                t = anchor + step + 1
                x, y = to_world(float(np.asarray(scene.ego.future_x_m)[step]),
                                float(np.asarray(scene.ego.future_y_m)[step]))
                heading = float(np.asarray(scene.ego.future_heading_rad)[step]) + pose["heading_rad"]
                centre = ego.occupancy_at_time(t).rect_center
                assert np.hypot(x + float(back) * np.cos(heading) - centre.x,
                                y + float(back) * np.sin(heading) - centre.y) < 1e-3
                checked_ego += 1
    assert checked_agents > 2000 and checked_ego > 500


@pytest.mark.real_data(COMMONROAD, "the CommonRoad scenarios")
def test_lines_lie_on_the_lanelet_bounds_with_their_markings(exported):
    """Every painted line of a scene lies on a bound of the library's lanelets whose marking reads as its type."""
    import shapely

    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard
    from drivemrp.sim.scene.model import LineType

    expected = _expected_line_types()
    out, _ = exported
    by_type = {}
    for path in list_scene_files(out):
        network = _library_scenario(COMMONROAD / f"{path.stem}.xml").lanelet_network
        bounds = {kind: [] for kind in LineType}
        for lanelet in network.lanelets:
            for vertices, marking in ((lanelet.left_vertices, lanelet.line_marking_left_vertices),
                                      (lanelet.right_vertices, lanelet.line_marking_right_vertices)):
                bounds[expected[marking.name]].append(shapely.LineString(vertices))
        shard = read_scene_shard(path)
        meta = shard.metas[0]
        scene, _ = shard.scene(0)
        pose = meta.attributes["ego_pose_global"]
        c, s = np.cos(pose["heading_rad"]), np.sin(pose["heading_rad"])
        roads = scene.road_map
        for k in np.flatnonzero(np.asarray(roads.line_valid)):
            kind = LineType(int(np.asarray(roads.line_type)[k]))
            if kind not in (LineType.DASHED, LineType.SOLID, LineType.DOUBLE_SOLID):
                continue
            mid = (np.asarray(roads.line_start_xy_m)[k] + np.asarray(roads.line_end_xy_m)[k]) / 2
            point = shapely.Point(pose["x_m"] + c * mid[0] - s * mid[1], pose["y_m"] + s * mid[0] + c * mid[1])
            assert min(line.distance(point) for line in bounds[kind]) < 0.06, (path.stem, kind)
            by_type[kind] = by_type.get(kind, 0) + 1
    assert by_type.get(LineType.DASHED, 0) > 20 and by_type.get(LineType.SOLID, 0) > 5


@pytest.mark.real_data(COMMONROAD, "the CommonRoad scenarios")
def test_the_longest_observed_car_is_the_default_ego(tmp_path):
    from drivemrp.sim.scene.model import SceneLimits
    from drivemrp.sim.sources.commonroad.scenario_reader import CommonRoadScenario

    scenario = CommonRoadScenario(COMMONROAD / "USA_US101-4_1_T-1.xml")
    library = _library_scenario(COMMONROAD / "USA_US101-4_1_T-1.xml")
    lengths = {o.obstacle_id: len(o.prediction.trajectory.state_list) + 1 for o in library.dynamic_obstacles}
    longest = max(lengths.values())
    expected = min(i for i, n in lengths.items() if n == longest)
    (row,) = scenario.egos("longest", SceneLimits(), 1.0, 1.0)
    assert scenario.tracks.track_ids[row] == str(expected)
    assert len(scenario.egos("all", SceneLimits(), 1.0, 1.0)) > 1


# A hand-written scenario in the 2020a format of the shared files: two lanes side by side along +x (right lane
# y in [-3.5, 0], left lane y in [0, 3.5]), the line between them MARKING; the ego (id 100) drives at 10 m/s in
# the right lane and moves to the left one between 2.5 s and 5.5 s; a car (id 101) drives far ahead in the left
# lane.
def _point(x, y):
    return f"<point><x>{x:.4f}</x><y>{y:.4f}</y></point>"


def _bound(tag, y, marking):
    points = "".join(_point(x, y) for x in np.linspace(-100.0, 300.0, 9))
    return f"<{tag}>{points}<lineMarking>{marking}</lineMarking></{tag}>"


def _obstacle(obstacle_id, xs, ys, headings, speed):
    states = []
    for t, (x, y, heading) in enumerate(zip(xs, ys, headings)):
        body = (f"<position>{_point(x, y)}</position><orientation><exact>{heading:.6f}</exact></orientation>"
                f"<time><exact>{t}</exact></time><velocity><exact>{speed}</exact></velocity>")
        states.append(f"<initialState>{body}<acceleration><exact>0.0</exact></acceleration></initialState>"
                      if t == 0 else f"<state>{body}</state>")
    return (f'<dynamicObstacle id="{obstacle_id}"><type>car</type><shape><rectangle><length>4.5</length>'
            f"<width>1.8</width></rectangle></shape>{states[0]}<trajectory>{''.join(states[1:])}</trajectory>"
            f"</dynamicObstacle>")


def write_lane_change_scenario(path, marking: str, declare_neighbours: bool = True):
    steps = np.arange(61)
    t = steps * 0.1
    x = 10.0 * t
    progress = np.clip((t - 2.5) / 3.0, 0.0, 1.0)
    y = -1.75 + 3.5 * (1 - np.cos(np.pi * progress)) / 2
    dy = np.where((t > 2.5) & (t < 5.5), 3.5 * np.pi / 6.0 * np.sin(np.pi * progress), 0.0)
    heading = np.arctan2(dy, 10.0)
    left_of_1 = '<adjacentLeft drivingDir="same" ref="2"/>' if declare_neighbours else ""
    right_of_2 = '<adjacentRight drivingDir="same" ref="1"/>' if declare_neighbours else ""
    lanes = (f'<lanelet id="1">{_bound("leftBound", 0.0, marking)}{_bound("rightBound", -3.5, "solid")}'
             f'{left_of_1}<laneletType>urban</laneletType></lanelet>'
             f'<lanelet id="2">{_bound("leftBound", 3.5, "solid")}{_bound("rightBound", 0.0, marking)}'
             f'{right_of_2}<laneletType>urban</laneletType></lanelet>')
    ahead = _obstacle(101, 150.0 + x, np.full(61, 1.75), np.zeros(61), 10.0)
    xml = ('<?xml version="1.0" ?><commonRoad author="drivemrp tests" affiliation="-" source="hand-written" '
           'benchmarkID="DEU_Test-1_1_T-1" commonRoadVersion="2020a" date="2026-12-24" timeStepSize="0.1">'
           "<location><geoNameId>-999</geoNameId><gpsLatitude>999</gpsLatitude><gpsLongitude>999</gpsLongitude>"
           f"</location><scenarioTags><urban/></scenarioTags>{lanes}{_obstacle(100, x, y, heading, 10.0)}{ahead}"
           "</commonRoad>")
    path.write_text(xml, encoding="utf-8")


@pytest.mark.parametrize("marking, label, declared", [("solid", "illegal_lane_change", True), ("dashed", "no_risk", True),
                                                      ("dashed", "no_risk", False)])
def test_a_lane_change_over_a_solid_marking_is_illegal_and_over_a_dashed_one_is_not(tmp_path, marking, label,
                                                                                      declared):
    """``declared=False``: the file names no neighbours; the line between the lanes still runs inside the road
    (not along its outline), so it keeps its paint instead of becoming a road edge."""
    from drivemrp.render.score_job import score_candidates
    from drivemrp.sim.scene.model import LineType
    from drivemrp.sim.sources.commonroad.export import export_commonroad
    from drivemrp.sim.sources.export_config import SceneExportConfig
    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard

    write_lane_change_scenario(tmp_path / "lane_change.xml", marking, declare_neighbours=declared)
    summary = export_commonroad(tmp_path / "lane_change.xml", tmp_path / "scenes", SceneExportConfig(),
                                workers=1, progress=False)
    assert summary["by_status"] == {"written": 1}, summary
    (path,) = list_scene_files(tmp_path / "scenes")
    shard = read_scene_shard(path)
    assert {m.attributes["ego_obstacle_id"] for m in shard.metas} == {"100"}   # observed as long, lower id
    scene, _ = shard.scene(0)
    types = np.asarray(scene.road_map.line_type)[np.asarray(scene.road_map.line_valid)]
    assert (LineType.SOLID if marking == "solid" else LineType.DASHED) in types
    score_candidates(tmp_path / "scenes", None, tmp_path / "logged.jsonl", logged=True, progress=False)
    records = {r["scene_id"]: r for r in map(json.loads, (tmp_path / "logged.jsonl").read_text().splitlines())}
    crossing = [r for sid, r in records.items() if sid.endswith(("-020", "-030"))]   # t0 at 2 s and 3 s
    assert len(crossing) == 2
    assert all(r["label"] == label for r in crossing), [(r["scene_id"], r["label"], r["labels"]) for r in crossing]


def test_bad_files_are_one_line_errors_naming_the_file(tmp_path):
    from drivemrp.errors import DriveMRPError
    from drivemrp.sim.sources.commonroad.export import export_commonroad, find_commonroad_files
    from drivemrp.sim.sources.export_config import SceneExportConfig

    (tmp_path / "broken.xml").write_text("<commonRoad><lanelet id='1'>", encoding="utf-8")
    summary = export_commonroad(tmp_path, tmp_path / "out", SceneExportConfig(), workers=1, progress=False)
    assert summary["by_status"] == {"failed": 1}
    assert "broken.xml: not a readable CommonRoad scenario" in summary["failed"][0]["error"]
    with pytest.raises(DriveMRPError, match="no CommonRoad scenario files"):
        find_commonroad_files(tmp_path / "out", SceneExportConfig())
    with pytest.raises(DriveMRPError, match="CommonRoad data root not found"):
        find_commonroad_files(tmp_path / "absent", SceneExportConfig())


def test_circle_and_polygon_obstacles_become_boxes_of_their_size():
    from commonroad.geometry.obstacle_shapes.circle_obstacle_shape import CircleObstacleShape
    from commonroad.geometry.obstacle_shapes.polygon_obstacle_shape import PolygonObstacleShape
    from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape
    from commonroad.scenario.state import InitialState

    from drivemrp.sim.sources.commonroad.scenario_reader import _box

    state = InitialState(time_step=0, position=np.array([10.0, 5.0]), orientation=0.5, velocity=1.0)
    assert np.allclose(_box(CircleObstacleShape(radius=1.5), state), (10.0, 5.0, 0.5, 3.0, 3.0))
    polygon = PolygonObstacleShape(vertices=np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]))
    assert np.allclose(_box(polygon, state), (10.0, 5.0, 0.5, 4.0, 2.0))
    # A rectangle whose reference point is its rear axle: the box centre lies ahead of the position.
    shifted = RectObstacleShape(width=1.8, length=4.5, origin_x_shift=-1.2)
    x, y, heading, length, width = _box(shifted, state)
    assert np.allclose((x, y), (10.0 + 1.2 * np.cos(0.5), 5.0 + 1.2 * np.sin(0.5))) and (length, width) == (4.5, 1.8)
