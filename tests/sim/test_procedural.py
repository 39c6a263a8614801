import jax
import numpy as np
import shapely

from drivemrp.sim.geometry import box_corners
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.scene.model import AgentType, LineType, scene_to_flat
from drivemrp.sim.scene.stats import folder_stats
from drivemrp.sim.scene.model import stack_scenes


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def test_deterministic_per_seed_and_index(scene_config):
    first, meta_first = generate_scene(scene_config, 11, 5)
    again, meta_again = generate_scene(scene_config, 11, 5)
    assert _same(first, again) and meta_first == meta_again
    other_seed, _ = generate_scene(scene_config, 12, 5)
    other_index, _ = generate_scene(scene_config, 11, 6)
    assert not _same(first, other_seed)
    assert not _same(first, other_index)


def test_every_scene_is_valid(procedural_scenes):
    stack_scenes([scene for scene, _ in procedural_scenes]).validate()


def test_no_two_agents_overlap_at_t0_nor_the_ego(procedural_scenes):
    checked = 0
    for scene, meta in procedural_scenes:
        agents = scene.agents
        t0 = scene.current_index
        rows = np.flatnonzero(np.asarray(agents.valid)[:, t0])
        polygons = [shapely.Polygon(box_corners(agents.x_m[i, t0], agents.y_m[i, t0], agents.heading_rad[i, t0],
                                                agents.length_m[i], agents.width_m[i])) for i in rows]
        ego = shapely.Polygon(box_corners(scene.ego.rear_axle_to_center_m, 0.0, 0.0, scene.ego.length_m,
                                          scene.ego.width_m))
        for k, polygon in enumerate(polygons):
            assert polygon.intersection(ego).area < 1e-9, (meta.scene_id, "ego", int(rows[k]))
            for other in polygons[k + 1:]:
                assert polygon.intersection(other).area < 1e-9, meta.scene_id
                checked += 1
    assert checked > 10_000


def test_all_layouts_line_types_and_agent_types_appear(procedural_scenes):
    layouts = {meta.scenario_type for _, meta in procedural_scenes}
    assert layouts == {"straight", "curve", "intersection", "merge"}
    line_types = set()
    agent_types = set()
    for scene, _ in procedural_scenes:
        line_types |= set(np.asarray(scene.road_map.line_type)[np.asarray(scene.road_map.line_valid)].tolist())
        present = np.asarray(scene.agents.valid).any(-1)
        agent_types |= set(np.asarray(scene.agents.agent_type)[present].tolist())
    assert {LineType.DASHED, LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE, LineType.STOP_LINE} <= line_types
    assert {AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE, AgentType.STATIC_OBJECT} <= agent_types


def test_road_geometry_within_configured_ranges(procedural_scenes, scene_config):
    lanes_lo, lanes_hi = scene_config.layout.lanes_ego_direction
    width_lo, width_hi = scene_config.layout.lane_width_m
    crosswalk_scenes = 0
    for scene, meta in procedural_scenes:
        attrs = meta.attributes
        assert lanes_lo <= attrs["lanes_ego_direction"] <= lanes_hi
        assert width_lo <= attrs["lane_width_m"] <= width_hi
        road = scene.road_map
        assert road.drivable_valid.any()
        if meta.scenario_type == "intersection":
            assert road.crosswalk_valid.any(-1).sum() == 4
            crosswalk_scenes += 1
        # The ego (rear axle at the origin) stands on the drivable area.
        polygons = [shapely.Polygon(p[v]) for p, v in zip(road.drivable_xy_m, road.drivable_valid) if v.sum() >= 3]
        assert shapely.union_all(polygons).buffer(0.5).contains(shapely.Point(0.0, 0.0)), meta.scene_id
    assert crosswalk_scenes > 0


def test_ego_history_is_kinematically_consistent(procedural_scenes):
    for scene, meta in procedural_scenes:
        ego = scene.ego
        dt = float(scene.time_s[1] - scene.time_s[0])
        x, y = np.asarray(ego.x_m, np.float64), np.asarray(ego.y_m, np.float64)
        vx, vy = np.asarray(ego.vx_mps, np.float64), np.asarray(ego.vy_mps, np.float64)
        ax, ay = np.asarray(ego.ax_mps2, np.float64), np.asarray(ego.ay_mps2, np.float64)
        # Displacement = trapezoid of velocity; velocity change = trapezoid of acceleration (the trapezoid
        # rule errs by about dt^3/12 times the second derivative: looser on fast swings like ramps).
        np.testing.assert_allclose(np.diff(x), (vx[1:] + vx[:-1]) / 2 * dt, atol=5e-3, err_msg=meta.scene_id)
        np.testing.assert_allclose(np.diff(y), (vy[1:] + vy[:-1]) / 2 * dt, atol=5e-3, err_msg=meta.scene_id)
        np.testing.assert_allclose(np.diff(vx), (ax[1:] + ax[:-1]) / 2 * dt, atol=2e-2, err_msg=meta.scene_id)
        np.testing.assert_allclose(np.diff(vy), (ay[1:] + ay[:-1]) / 2 * dt, atol=2e-2, err_msg=meta.scene_id)
        speed = np.hypot(vx, vy)
        # The configured range bounds the speed along the lane centre; an offset lane on a curve is a few
        # percent longer or shorter.
        assert (speed <= 30.0 * 1.05).all() and (speed >= 0).all()
        moving = speed > 0.5
        heading_of_velocity = np.arctan2(vy, vx)
        np.testing.assert_allclose(np.asarray(ego.heading_rad)[moving], heading_of_velocity[moving], atol=2e-3)
        assert abs(meta.attributes["ego_speed_mps"] - speed[-1]) < 0.02


def test_agent_tracks_are_plausible(procedural_scenes):
    lane_changes = 0
    for scene, meta in procedural_scenes:
        agents = scene.agents
        rows = np.flatnonzero(np.asarray(agents.valid).any(-1))
        speed = np.hypot(agents.vx_mps[rows], agents.vy_mps[rows])
        kinds = np.asarray(agents.agent_type)[rows]
        assert (speed[kinds == AgentType.PEDESTRIAN] < 2.5).all()
        assert (speed[kinds == AgentType.STATIC_OBJECT] == 0).all()
        assert (speed <= 45).all()
        dt = float(scene.time_s[1] - scene.time_s[0])
        # Positions follow the velocities (same trapezoid check as the ego, looser: IDM steps).
        dx = np.diff(agents.x_m[rows], axis=-1)
        np.testing.assert_allclose(dx, (agents.vx_mps[rows, 1:] + agents.vx_mps[rows, :-1]) / 2 * dt, atol=0.1)
        # Lane changes: a vehicle whose lateral offset to its own start heading grows by most of a lane.
        vehicles = rows[kinds == AgentType.VEHICLE]
        t0 = scene.current_index
        h0 = agents.heading_rad[vehicles, t0]
        lateral = (-(agents.x_m[vehicles, -1] - agents.x_m[vehicles, t0]) * np.sin(h0)
                   + (agents.y_m[vehicles, -1] - agents.y_m[vehicles, t0]) * np.cos(h0))
        lane_changes += int((np.abs(lateral) > 1.5).sum())
    assert lane_changes > 0


def test_front_camera_resembles_cam_f0(procedural_scenes):
    for scene, meta in procedural_scenes[:50]:
        camera = scene.camera
        width, height = np.asarray(camera.image_size_px)
        assert (width, height) == (1920, 1080)
        fov = 2 * np.degrees(np.arctan(width / 2 / camera.intrinsics[0, 0]))
        assert 60 <= fov <= 70
        ego_from_camera = np.linalg.inv(camera.camera_from_ego)
        assert 1.4 <= ego_from_camera[2, 3] <= 1.65
        # A point on the road 20 m ahead projects to the lower half, centred; one 1 km ahead lies just above
        # the image centre (the camera pitches down, so the horizon rises).
        for distance, rows in ((20.0, (height / 2, height)), (1000.0, (height / 2 - 100, height / 2 + 10))):
            point = camera.camera_from_ego @ np.array([distance, 0.0, 0.0, 1.0])
            pixel = camera.intrinsics @ point[:3]
            u, v = pixel[:2] / pixel[2]
            assert abs(u - width / 2) < 20
            assert rows[0] < v < rows[1], (distance, v)


def test_scenes_are_diverse(procedural_scenes):
    scenes = stack_scenes([scene for scene, _ in procedural_scenes])
    stats = folder_stats(scenes, [meta.scenario_type for _, meta in procedural_scenes])
    assert stats.exact_duplicates == 0
    assert stats.near_duplicate_share < 0.01
    assert stats.nearest_neighbour_median > 0.5


def test_padding_follows_the_limits(scene_config):
    from drivemrp.config import load_config
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig

    small = load_config(ProceduralSceneConfig, None, ["limits.max_agents=8", "limits.max_line_segments=64",
                                                      "limits.num_future_steps=10"])
    scene, _ = generate_scene(small, 0, 3)
    flat = scene_to_flat(scene)
    assert flat["agents.x_m"].shape == (8, 31)
    assert flat["road_map.line_type"].shape == (64,)
    scene.validate()


def test_creeping_egos_so_slow_paths_are_not_all_hard_stops(procedural_scenes, scene_config):
    import dataclasses

    from drivemrp.sim.sources.procedural.generator import generate_scene

    def creeping_share(scenes):
        speeds = np.array([meta.attributes["ego_speed_mps"] for _, meta in scenes])
        limits = np.array([meta.attributes["speed_limit_mps"] for _, meta in scenes])
        # Below the slowest regular draw (0.3 of the limit) yet moving: only a creeping ego is there.
        return float(np.mean((speeds > 0.1) & (speeds < 0.3 * limits - 0.5)))

    assert scene_config.ego.creeping_probability == 0.2
    share = creeping_share([generate_scene(scene_config, 7, index) for index in range(200)])
    # 0.2 of the 92 % that move, less those whose history forced them faster.
    assert 0.1 < share < 0.3, share
    never = dataclasses.replace(scene_config, ego=dataclasses.replace(scene_config.ego, creeping_probability=0.0))
    assert creeping_share([generate_scene(never, 7, index) for index in range(100)]) < 0.03
