"""Frame changes against libraries we did not write: shapely's affine transforms for points and vectors,
scipy's Rotation for quaternions (which orders them x, y, z, w: a different convention to get wrong),
and the real AV2 pose stream."""

import jax.numpy as jnp
import numpy as np
import pytest
import shapely
from scipy.spatial.transform import Rotation
from shapely import affinity

from drivemrp.sim.frames import quaternion_to_matrix, quaternion_yaw, rotate_vectors, transform_points
from tests.conftest import SHARED_DATA

AV2_POSES = SHARED_DATA / "av2" / "sensor_adcf7d18" / "city_SE3_egovehicle.feather"


def _shapely_points(xy):
    return shapely.multipoints(xy)


@pytest.mark.parametrize("xp", [np, jnp])
def test_points_into_a_pose_frame_equal_shapelys_inverse_transform(xp):
    rng = np.random.default_rng(0)
    points = rng.uniform(-50, 50, (200, 2))
    for origin, heading in ((np.array([12.5, -3.0]), 0.9), (np.array([-400.0, 250.0]), -2.7), (np.zeros(2), 0.0)):
        got = np.asarray(transform_points(xp.asarray(points), xp.asarray(origin), heading, xp=xp))
        moved = affinity.rotate(affinity.translate(_shapely_points(points), -origin[0], -origin[1]), -heading,
                                origin=(0, 0), use_radians=True)
        np.testing.assert_allclose(got, shapely.get_coordinates(moved), atol=2e-4)


@pytest.mark.parametrize("xp", [np, jnp])
def test_points_and_vectors_keep_any_batch_shape(xp):
    """Tracks are (agents, steps, 2) and footprints (..., 4, 2): a (3, 5, 2) batch equals its 15 rows done flat."""
    rng = np.random.default_rng(4)
    points = rng.uniform(-50, 50, (3, 5, 2))
    origin, heading = np.array([7.0, -2.0]), 0.4
    batched = np.asarray(transform_points(xp.asarray(points), xp.asarray(origin), heading, xp=xp))
    flat = np.asarray(transform_points(xp.asarray(points.reshape(15, 2)), xp.asarray(origin), heading, xp=xp))
    assert batched.shape == (3, 5, 2)
    np.testing.assert_allclose(batched.reshape(15, 2), flat, atol=1e-5)
    angles = rng.uniform(-np.pi, np.pi, (3, 5))
    rotated = np.asarray(rotate_vectors(xp.asarray(points), xp.asarray(angles), xp=xp))
    assert rotated.shape == (3, 5, 2)
    np.testing.assert_allclose(rotated.reshape(15, 2), np.asarray(rotate_vectors(
        xp.asarray(points.reshape(15, 2)), xp.asarray(angles.reshape(15)), xp=xp)), atol=1e-5)


def test_a_pose_sees_itself_at_the_origin_and_its_heading_as_plus_x():
    origin, heading = np.array([3.0, 4.0]), np.pi / 3
    ahead = origin + 10 * np.array([np.cos(heading), np.sin(heading)])
    left = origin + 2 * np.array([-np.sin(heading), np.cos(heading)])
    got = transform_points(np.stack([origin, ahead, left]), origin, heading)
    np.testing.assert_allclose(got, [[0, 0], [10, 0], [0, 2]], atol=1e-12)


@pytest.mark.parametrize("xp", [np, jnp])
def test_vectors_rotate_as_shapely_rotates(xp):
    rng = np.random.default_rng(1)
    vectors = rng.uniform(-20, 20, (100, 2))
    angles = rng.uniform(-np.pi, np.pi, 100)
    got = np.asarray(rotate_vectors(xp.asarray(vectors), xp.asarray(angles), xp=xp))
    want = np.array([shapely.get_coordinates(affinity.rotate(shapely.Point(v), a, origin=(0, 0), use_radians=True))[0]
                     for v, a in zip(vectors, angles)])
    np.testing.assert_allclose(got, want, atol=2e-4)


def test_quaternions_equal_scipys_rotation():
    rng = np.random.default_rng(2)
    for wxyz in rng.normal(size=(50, 4)) * rng.uniform(0.1, 5.0, (50, 1)):   # not normalised on purpose
        want = Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]]).as_matrix()
        np.testing.assert_allclose(quaternion_to_matrix(wxyz), want, atol=1e-12)


def test_yaw_equals_scipys_intrinsic_zyx_yaw():
    rng = np.random.default_rng(3)
    quaternions = rng.normal(size=(500, 4))
    quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
    want = Rotation.from_quat(quaternions[:, [1, 2, 3, 0]]).as_euler("ZYX")[:, 0]
    got = quaternion_yaw(*quaternions.T)
    np.testing.assert_allclose(np.angle(np.exp(1j * (got - want))), 0.0, atol=1e-9)


@pytest.mark.real_data(AV2_POSES, "the AV2 sensor log's ego poses")
def test_real_av2_poses_yaw_and_rotation_agree_with_scipy():
    import pyarrow.feather as feather

    table = feather.read_table(AV2_POSES).to_pandas()
    quaternions = table[["qw", "qx", "qy", "qz"]].to_numpy()[::50]
    yaw = quaternion_yaw(*quaternions.T)
    rotations = Rotation.from_quat(quaternions[:, [1, 2, 3, 0]])
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - rotations.as_euler("ZYX")[:, 0]))), 0.0, atol=1e-9)
    for wxyz, matrix in zip(quaternions[:20], rotations.as_matrix()[:20]):
        np.testing.assert_allclose(quaternion_to_matrix(wxyz), matrix, atol=1e-12)
    # A car on a road: the ego's x axis stays nearly level (pitch and roll of a few degrees at most).
    assert np.abs(rotations.as_euler("ZYX")[:, 1:]).max() < np.radians(10)
