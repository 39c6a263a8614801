import dataclasses
import json

import cv2
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.render.camera_projection import PinholeCamera, clip_and_project_polygons, clip_polygon
from drivemrp.render.front_view import draw_trajectory_front, render_front_base
from drivemrp.render.render_config import FrontViewConfig
from tests.conftest import SHARED_DATA
from tests.render.scene_builders import level_camera_from_ego, straight_road_scene

WAYMO = SHARED_DATA / "waymo_front_camera" / "front_camera_frame.json"


def _waymo_camera(frame: dict) -> PinholeCamera:
    camera = frame["camera"]
    f_u, f_v, c_u, c_v, k1, k2, p1, p2, k3 = camera["intrinsic"]
    intrinsics = np.array([[f_u, 0.0, c_u], [0.0, f_v, c_v], [0.0, 0.0, 1.0]])
    # Waymo's camera frame is x forward, y left, z up; ours is OpenCV's (x right, y down, z forward).
    opencv_from_waymo = np.eye(4)
    opencv_from_waymo[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    camera_from_ego = opencv_from_waymo @ np.linalg.inv(np.array(camera["extrinsic_camera_to_vehicle"]))
    return PinholeCamera(intrinsics, np.array([k1, k2, p1, p2, k3]), camera_from_ego, camera["width"],
                         camera["height"])


def _box_corners(box: dict) -> np.ndarray:
    c, s = np.cos(box["heading"]), np.sin(box["heading"])
    corners = []
    for dx in (-0.5, 0.5):
        for dy in (-0.5, 0.5):
            for dz in (-0.5, 0.5):
                lx, ly = dx * box["length"], dy * box["width"]
                corners.append([box["center_x"] + c * lx - s * ly, box["center_y"] + s * lx + c * ly,
                                box["center_z"] + dz * box["height"]])
    return np.array(corners)


@pytest.mark.real_data(WAYMO, "the Waymo front camera frame with its calibration")
def test_waymo_laser_labels_project_onto_waymos_own_2d_boxes():
    frame = json.loads(WAYMO.read_text())
    camera = _waymo_camera(frame)
    labels = {label["id"]: label["box"] for label in frame["laser_labels"]}
    errors = []
    for projected in frame["projected_lidar_labels_front"]:
        pixels, in_front = camera.project_ego_points(_box_corners(labels[projected["id"].removesuffix("_FRONT")]))
        assert in_front.all()
        size = [camera.width_px, camera.height_px]
        low, high = np.clip(pixels.min(0), 0, size), np.clip(pixels.max(0), 0, size)
        box = projected["box"]
        errors.append([(low[0] + high[0]) / 2 - box["center_x"], (low[1] + high[1]) / 2 - box["center_y"],
                       high[0] - low[0] - box["length"], high[1] - low[1] - box["width"]])
    errors = np.abs(np.array(errors))
    assert len(errors) >= 10
    # The README's figure: every component (centre u, v; size u, v) within 0.06 px in the median, none off
    # by more than a quarter pixel (measured: medians 0.056 / 0.002 / 0.022 / 0.001, worst 0.149).
    assert np.median(errors, 0).max() <= 0.06, np.median(errors, 0)
    assert errors.max() <= 0.25, errors.max()


def test_zero_distortion_shortcut_matches_opencv():
    camera = PinholeCamera(np.array([[800.0, 0, 640], [0, 790.0, 360], [0, 0, 1]]), np.zeros(5), np.eye(4), 1280, 720)
    points = np.random.default_rng(0).uniform([-5, -3, 1], [5, 3, 60], (50, 3))
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.intrinsics, np.zeros(5))
    assert np.allclose(camera.project_camera_points(points), expected.reshape(-1, 2), atol=1e-6)


def test_resized_camera_scales_pixels():
    camera = PinholeCamera(np.array([[800.0, 0, 639.5], [0, 800.0, 359.5], [0, 0, 1]]), np.zeros(5), np.eye(4),
                           1280, 720)
    small = camera.resized(640)
    assert (small.width_px, small.height_px) == (640, 360)
    point = np.array([[1.0, 0.5, 10.0]])
    big_px, small_px = camera.project_camera_points(point), small.project_camera_points(point)
    assert np.allclose((big_px + 0.5) / 2 - 0.5, small_px)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=3, max_size=8),
       st.floats(-1, 1), st.floats(-1, 1), st.floats(-5, 5))
def test_clipping_by_a_half_plane_matches_shapely(points, a, b, offset):
    polygon = shapely.Polygon(points).convex_hull
    if polygon.geom_type != "Polygon" or polygon.area < 1e-3 or abs(a) + abs(b) < 1e-2:
        return
    ring = np.array(polygon.exterior.coords)[:-1]
    clipped = clip_polygon(np.c_[ring, np.ones(len(ring))], np.array([[a, b, 0.0, offset]]))
    # The half-plane a x + b y + offset >= 0 as a huge shapely polygon.
    normal = np.array([a, b]) / np.hypot(a, b)
    foot = -offset * np.array([a, b]) / (a * a + b * b)
    along = np.array([-normal[1], normal[0]]) * 1e3
    half_plane = shapely.Polygon([foot - along, foot + along, foot + along + normal * 1e3, foot - along + normal * 1e3])
    expected = polygon.intersection(half_plane).area
    got = shapely.Polygon(clipped[:, :2]).area if len(clipped) >= 3 else 0.0
    assert got == pytest.approx(expected, abs=1e-6 + 1e-6 * polygon.area)


def test_geometry_behind_the_camera_produces_no_pixels():
    scene = straight_road_scene(camera_from_ego=level_camera_from_ego())
    config = FrontViewConfig(width_px=640, draw_legend=False)
    base = render_front_base(scene, config)
    t = np.arange(1, 31) * 0.1
    backwards = -5.0 - 5.0 * t                      # all poses behind the rear axle, behind the camera
    image = draw_trajectory_front(base, config, backwards, np.zeros(30), np.zeros(30), np.full(30, 5.0),
                                  ego_width_m=2.0)
    assert np.array_equal(image, base.ground)
    forward = draw_trajectory_front(base, config, 10.0 * t, np.zeros(30), np.zeros(30), np.full(30, 10.0),
                                    ego_width_m=2.0)
    changed = np.abs(forward.astype(int) - base.ground.astype(int)).sum(-1) > 30
    assert changed.sum() > 1000
    rows = np.flatnonzero(changed.any(1))
    assert rows.min() > base.camera.intrinsics[1, 2]     # on the ground: below the horizon of a level camera


def test_polygons_straddling_the_near_plane_are_clipped_not_wrapped():
    camera = PinholeCamera(np.array([[500.0, 0, 320], [0, 500.0, 180], [0, 0, 1]]), np.zeros(5), np.eye(4), 640, 360)
    planes = camera.frustum_planes(0.5)
    quad = np.array([[-1.0, 1.5, -5.0], [1.0, 1.5, -5.0], [1.0, 1.5, 20.0], [-1.0, 1.5, 20.0]])  # ground, z -5..20
    ((index, pixels),) = clip_and_project_polygons(camera, [quad], planes)
    assert index == 0 and np.isfinite(pixels).all()
    assert pixels[:, 1].max() <= 180 + 500 * 1.5 / 0.5 + 1e-6     # nothing from behind the near plane
    assert clip_and_project_polygons(camera, [quad - [0, 0, 30.0]], planes) == []


def test_front_view_agent_box_sits_where_its_corners_project():
    scene = straight_road_scene(with_agent=True, camera_from_ego=level_camera_from_ego())
    config = FrontViewConfig(width_px=640, draw_legend=False)
    base = render_front_base(scene, config)
    assert base.agents_mask.any()
    rows, cols = np.nonzero(base.agents_mask)
    pixels, _ = base.camera.project_ego_points(np.array([[17.75, 0.95, 0.0], [17.75, -0.95, 1.6]]))
    assert abs(cols.min() - pixels[:, 0].min()) < 3 and abs(cols.max() - pixels[:, 0].max()) < 3


def _off_centre_camera():
    """fx != fy and a principal point off the image centre, so swapped terms show."""
    return PinholeCamera(np.array([[800.0, 0.0, 610.0], [0.0, 700.0, 330.0], [0.0, 0.0, 1.0]]), np.zeros(5), np.eye(4),
                         1280, 720)


def _ray(camera, u, v):
    """The camera-frame direction through pixel (u, v) (depth 1), from the inverse of K."""
    return np.linalg.inv(camera.intrinsics) @ np.array([u, v, 1.0])


@pytest.mark.parametrize("margin", [0.25, 0.1])
def test_frustum_sides_pass_through_the_widened_image_border(margin):
    """Each side plane holds the rays through its widened border (pixels -m W, (1 + m) W, -m H, (1 + m) H),
    faces inward, and the near plane is z = near: checked on rays back-projected through K, not on the
    formula."""
    camera = _off_centre_camera()
    near = 0.7
    planes = camera.frustum_planes(near, margin=margin)
    assert planes.shape == (5, 4)
    left, right = -margin * camera.width_px, (1 + margin) * camera.width_px
    top, bottom = -margin * camera.height_px, (1 + margin) * camera.height_px
    borders = {1: [(left, v) for v in (0.0, 300.0, 720.0)], 2: [(right, v) for v in (0.0, 300.0, 720.0)],
               3: [(u, top) for u in (0.0, 500.0, 1280.0)], 4: [(u, bottom) for u in (0.0, 500.0, 1280.0)]}
    for index, pixels in borders.items():
        for u, v in pixels:
            for depth in (1.0, 25.0):
                point = depth * _ray(camera, u, v)
                assert planes[index, :3] @ point + planes[index, 3] == pytest.approx(0.0, abs=1e-9), (index, u, v)
    inside = np.array([depth * _ray(camera, u, v) for u in (left + 1, 640.0, right - 1)
                       for v in (top + 1, 360.0, bottom - 1) for depth in (near + 0.01, 40.0)])
    assert (inside @ planes[:, :3].T + planes[:, 3] > 0).all()
    outside = [2.0 * _ray(camera, left - 5, 360.0), 2.0 * _ray(camera, right + 5, 360.0),
               2.0 * _ray(camera, 640.0, top - 5), 2.0 * _ray(camera, 640.0, bottom + 5),
               (near - 0.01) * _ray(camera, 640.0, 360.0)]
    for point, plane in zip(outside, (1, 2, 3, 4, 0)):
        assert planes[plane, :3] @ point + planes[plane, 3] < 0, plane
    np.testing.assert_allclose(planes[0], [0.0, 0.0, 1.0, -near])


def test_polygons_culled_whole_or_clipped_each_keep_their_own_pixels():
    """Several polygons at once: wholly inside ones projected in one batch and split back in order, one just
    outside a side plane culled, one whose first vertex alone is behind the near plane clipped, and one outside
    two different planes (so not culled by either) whose clip is empty: left out."""
    camera = _off_centre_camera()
    planes = camera.frustum_planes(0.5)
    first_behind = np.array([[0.0, 1.5, -2.0], [1.0, 1.5, 10.0], [-1.0, 1.5, 10.0]])
    whole = [np.array([[0.0, 1.0, 8.0], [1.0, 1.0, 8.0], [1.0, 2.0, 9.0]]),
             np.array([[-2.0, 1.0, 12.0], [-1.0, 1.0, 12.0], [-1.0, 2.0, 13.0], [-2.0, 2.0, 13.0], [-2.5, 1.5, 12.5]]),
             np.array([[3.0, 0.0, 20.0], [4.0, 0.0, 20.0], [4.0, 1.0, 21.0], [3.0, 1.0, 21.0]])]
    # Just beyond the widened left border (u = -0.25 W), 0.3 m out at 10 m: wholly outside the side plane.
    x_border = (-0.25 * camera.width_px - 610.0) / 800.0 * 10.0
    beyond = np.array([[x_border - 0.3, 0.0, 10.0], [x_border - 0.3, 1.0, 10.0], [x_border - 1.0, 0.5, 10.0]])
    # Left of the left plane in front, and behind the near plane to the right: never inside both.
    nowhere = np.array([[-50.0, 0.0, 5.0], [-50.0, 0.0, -5.0], [10.0, 0.0, -5.0]])
    assert len(clip_polygon(nowhere, planes)) == 0
    # Just in front of the near plane (z 0.6-1.4: less than a unit inside it), and one with a vertex between the
    # camera and the near plane (z = 0.3).
    close = np.array([[0.0, 0.2, 0.6], [0.3, 0.2, 1.4], [-0.3, 0.2, 1.0]])
    between = np.array([[0.0, 0.05, 0.3], [0.5, 0.5, 6.0], [-0.5, 0.5, 6.0]])   # only the near plane cuts it
    polygons = [first_behind, beyond, nowhere, between, *whole, close]
    result = dict(clip_and_project_polygons(camera, polygons, planes))
    assert sorted(result) == [0, 3, 4, 5, 6, 7]                    # culled, and clipped to nothing, left out
    for index, polygon in zip((4, 5, 6, 7), [*whole, close]):
        np.testing.assert_allclose(result[index], camera.project_camera_points(polygon), atol=1e-9)
    np.testing.assert_allclose(result[3], camera.project_camera_points(clip_polygon(between, planes)))
    assert len(result[3]) == 4
    clipped = result[0]
    assert len(clipped) == 4 and np.isfinite(clipped).all()        # the vertex behind became two on z = 0.5
    near_pixels = camera.project_camera_points(clip_polygon(first_behind, planes))
    np.testing.assert_allclose(clipped, near_pixels)


def test_a_polygon_in_front_is_still_cut_by_the_side_planes():
    """Wholly in front of the near plane (that plane keeps all of it) and across the widened left border: the
    remaining planes still cut it, and every kept vertex satisfies every plane."""
    camera = _off_centre_camera()
    planes = camera.frustum_planes(0.5)
    x_border = (-0.25 * camera.width_px - 610.0) / 800.0 * 10.0
    quad = np.array([[x_border - 3.0, 0.0, 10.0], [x_border + 3.0, 0.0, 10.0], [x_border + 3.0, 1.0, 10.0],
                     [x_border - 3.0, 1.0, 10.0]])
    clipped = clip_polygon(quad, planes)
    assert (clipped @ planes[:, :3].T + planes[:, 3] >= -1e-9).all()
    assert clipped[:, 0].min() == pytest.approx(x_border, abs=1e-9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        camera.width_px = 10                      # a camera is a value: resized() makes another


def test_projection_edges_empty_input_default_near_plane_and_tiny_resizes():
    camera = _off_centre_camera()
    assert camera.project_camera_points(np.zeros((0, 3))).shape == (0, 2)
    pixels, front = camera.project_ego_points(np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.09]]))   # camera = ego frame
    assert front.tolist() == [True, False] and np.isfinite(pixels[0]).all() and np.isnan(pixels[1]).all()
    assert camera.resized(2).height_px == 1 and camera.resized(1).height_px == 1
    strip = PinholeCamera(camera.intrinsics, np.zeros(5), np.eye(4), 1280, 100)
    assert strip.resized(2).height_px == 1                                       # never 0 rows (0.16 rounds to 0)


def test_standard_front_camera_sits_where_its_constants_say_and_projects_as_opencv_does():
    from drivemrp.sim.scene import front_camera as fc

    camera = fc.standard_front_camera()
    assert bool(camera.present) and tuple(np.asarray(camera.image_size_px)) == fc.STANDARD_IMAGE_SIZE_PX
    camera_from_ego = np.asarray(camera.camera_from_ego, np.float64)
    ego_from_camera = np.linalg.inv(camera_from_ego)
    np.testing.assert_allclose(ego_from_camera[:3, 3], [fc.STANDARD_MOUNT_X_M, 0.0, fc.STANDARD_MOUNT_HEIGHT_M],
                               atol=1e-5)
    pitch = np.deg2rad(fc.STANDARD_PITCH_DOWN_DEG)
    # The optical axis (camera z) looks forward, tipped down by the pitch; camera x points to the ego's right.
    np.testing.assert_allclose(ego_from_camera[:3, 2], [np.cos(pitch), 0.0, -np.sin(pitch)], atol=1e-6)
    np.testing.assert_allclose(ego_from_camera[:3, 0], [0.0, -1.0, 0.0], atol=1e-6)
    intrinsics = np.asarray(camera.intrinsics, np.float64)
    width, height = fc.STANDARD_IMAGE_SIZE_PX
    half_fov = np.arctan((width / 2) / intrinsics[0, 0])
    assert np.rad2deg(2 * half_fov) == pytest.approx(fc.STANDARD_HORIZONTAL_FOV_DEG, abs=1e-3)
    # Points in the ego frame through OpenCV's own projection: far ahead at the camera's height lands on the
    # centre column, above the centre row by f tan(pitch); a point on the ground 20 m ahead below it.
    points = np.array([[1e4, 0.0, fc.STANDARD_MOUNT_HEIGHT_M], [20.0 + fc.STANDARD_MOUNT_X_M, 0.0, 0.0]])
    rvec, _ = cv2.Rodrigues(camera_from_ego[:3, :3])
    pixels, _ = cv2.projectPoints(points, rvec, camera_from_ego[:3, 3], intrinsics, np.zeros(5))
    pixels = pixels.reshape(-1, 2)
    assert pixels[0] == pytest.approx([width / 2, height / 2 - intrinsics[1, 1] * np.tan(pitch)], abs=0.05)
    assert pixels[1, 0] == pytest.approx(width / 2, abs=0.05)
    ground_angle = np.arctan2(fc.STANDARD_MOUNT_HEIGHT_M, 20.0) - pitch   # below the optical axis
    assert pixels[1, 1] == pytest.approx(height / 2 + intrinsics[1, 1] * np.tan(ground_angle), abs=0.05)
    ours, in_front = PinholeCamera.from_scene_camera(camera).project_ego_points(points)
    assert in_front.all()
    np.testing.assert_allclose(ours, pixels, atol=0.05)
