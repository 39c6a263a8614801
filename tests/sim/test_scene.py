import math

import jax
import numpy as np
import pytest

from drivemrp.errors import SceneFileError, SceneValidationError
from drivemrp.sim.scene.model import Scene, concatenate_scenes, index_scene, scene_from_flat, scene_to_flat, stack_scenes
from drivemrp.sim.scene.files import SCENE_SCHEMA_VERSION, npz_bytes, read_scene_shard, write_scene_shard


def _edit(scene: Scene, name: str, change) -> Scene:
    flat = {k: v.copy() for k, v in scene_to_flat(scene).items()}
    result = change(flat[name])
    if result is not None:
        flat[name] = result
    return scene_from_flat(flat)


def test_generated_scene_validates(one_scene):
    scene, _ = one_scene
    scene.validate()


def _set_nan(array):
    array[3, 12] = np.nan


@pytest.mark.parametrize("field, change, fragment", [
    ("agents.x_m", _set_nan, "non-finite value nan in a valid entry at [3, 12]"),
    ("agents.y_m", lambda a: a[:, :-1], "size of 'T'"),
    ("ego.heading_rad", lambda a: a.__setitem__(0, 4.0), "outside [-pi, pi]"),
    ("ego.x_m", lambda a: a.__setitem__(-1, 2.0), "ego frame at t0"),
    ("road_map.line_type", lambda a: a.__setitem__(0, 42), "not a LineType"),
    ("agents.agent_type", lambda a: a.astype(np.int64), "dtype int64, expected int32"),
    ("ego.valid", lambda a: a.__setitem__(-1, False), "valid at t0"),
    ("camera.intrinsics", lambda a: a.__setitem__((0, 0), -5.0), "focal lengths"),
    ("camera.camera_from_ego", lambda a: a.__setitem__((0, 0), 3.0), "rotation"),
    ("time_s", lambda a: a[::-1].copy(), "strictly increasing"),
])
def test_validate_names_the_broken_field(one_scene, field, change, fragment):
    scene, _ = one_scene
    bad = _edit(scene, field, change)
    with pytest.raises(SceneValidationError) as info:
        bad.validate(source="scene.npz")
    assert info.value.field == field
    assert fragment in str(info.value)
    assert str(info.value).startswith("scene.npz: scene field")


def test_validate_rejects_an_empty_map(one_scene):
    scene, _ = one_scene
    flat = {k: v.copy() for k, v in scene_to_flat(scene).items()}
    for mask in ("road_map.line_valid", "road_map.lane_centerline_valid", "road_map.drivable_valid"):
        flat[mask][...] = False
    with pytest.raises(SceneValidationError, match="empty map") as info:
        scene_from_flat(flat).validate()
    assert info.value.field == "road_map"


def test_nan_in_an_invalid_entry_is_fine(one_scene):
    scene, _ = one_scene
    flat = {k: v.copy() for k, v in scene_to_flat(scene).items()}
    free = np.flatnonzero(~flat["agents.valid"].any(-1))
    assert len(free), "expected a padding slot"
    flat["agents.x_m"][free[0]] = np.nan
    scene_from_flat(flat).validate()


@pytest.mark.parametrize("batch_shape", [(), (3,), (3, 4)])
def test_batches_of_any_shape_validate_and_index(procedural_scenes, batch_shape):
    count = int(np.prod(batch_shape)) if batch_shape else 1
    scenes = [scene for scene, _ in procedural_scenes[:count]]
    batch = stack_scenes(scenes)
    batch = jax.tree_util.tree_map(lambda leaf: leaf.reshape(batch_shape + leaf.shape[1:]), batch)
    assert batch.batch_shape == batch_shape
    batch.validate()
    if batch_shape:
        first = index_scene(batch, (0,) * len(batch_shape))
        for a, b in zip(jax.tree_util.tree_leaves(first), jax.tree_util.tree_leaves(scenes[0])):
            np.testing.assert_array_equal(a, b)


def test_batch_problem_is_found_in_any_member(procedural_scenes):
    scenes = [scene for scene, _ in procedural_scenes[:3]]
    scenes[2] = _edit(scenes[2], "agents.vx_mps", lambda a: a.__setitem__((0, 0), np.inf))
    with pytest.raises(SceneValidationError, match="agents.vx_mps"):
        stack_scenes(scenes).validate()


def test_scene_file_round_trip_is_bit_exact(tmp_path, procedural_scenes):
    scenes = [scene for scene, _ in procedural_scenes[:5]]
    metas = [meta for _, meta in procedural_scenes[:5]]
    path = tmp_path / "shard.npz"
    write_scene_shard(path, stack_scenes(scenes), metas)
    shard = read_scene_shard(path)
    assert shard.metas == tuple(metas)
    for i, original in enumerate(scenes):
        loaded, meta = shard.scene(i)
        for name, array in scene_to_flat(original).items():
            restored = scene_to_flat(loaded)[name]
            assert restored.dtype == array.dtype, name
            assert restored.tobytes() == array.tobytes(), name
        assert meta == metas[i]
    # Same content, same bytes: reruns and resumed runs write identical files.
    again = tmp_path / "again.npz"
    write_scene_shard(again, stack_scenes(scenes), metas)
    assert again.read_bytes() == path.read_bytes()
    assert not list(tmp_path.glob(".*.tmp")), "temporary files left behind"


def test_concatenate_joins_batches(procedural_scenes):
    a = stack_scenes([s for s, _ in procedural_scenes[:2]])
    b = stack_scenes([s for s, _ in procedural_scenes[2:5]])
    assert concatenate_scenes([a, b]).batch_shape == (5,)


def _write_one(path, one_scene):
    scene, meta = one_scene
    write_scene_shard(path, stack_scenes([scene]), [meta])
    return path


def test_truncated_file_is_a_one_line_error(tmp_path, one_scene):
    path = _write_one(tmp_path / "s.npz", one_scene)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(SceneFileError) as info:
        read_scene_shard(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_not_a_scene_file(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, a=np.zeros(3))
    with pytest.raises(SceneFileError, match="not a DriveMRP scene file"):
        read_scene_shard(path)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(SceneFileError, match="text.npz: not a scene file .*no zip header") as error:
        read_scene_shard(text)
    assert "pickle" not in str(error.value)  # not NumPy's advice to load pickles
    with pytest.raises(SceneFileError, match="not found"):
        read_scene_shard(tmp_path / "missing.npz")


def test_other_schema_version_is_refused(tmp_path, one_scene):
    import json

    from drivemrp.sim.scene.files import HEADER_KEY

    path = _write_one(tmp_path / "s.npz", one_scene)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    header = json.loads(arrays[HEADER_KEY].tobytes())
    header["schema_version"] = SCENE_SCHEMA_VERSION + 1
    arrays[HEADER_KEY] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    path.write_bytes(npz_bytes(arrays))
    with pytest.raises(SceneFileError, match=f"schema version {SCENE_SCHEMA_VERSION + 1}"):
        read_scene_shard(path)


def test_version_2_files_read_with_no_drivable_holes(tmp_path, one_scene):
    import json

    from drivemrp.sim.scene.files import HEADER_KEY

    path = _write_one(tmp_path / "s.npz", one_scene)
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files if name != "road_map.drivable_is_hole"}
    header = json.loads(arrays[HEADER_KEY].tobytes())
    header["schema_version"] = 2
    arrays[HEADER_KEY] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    path.write_bytes(npz_bytes(arrays))
    holes = np.asarray(read_scene_shard(path).scenes.road_map.drivable_is_hole)
    assert holes.shape == (1, np.asarray(one_scene[0].road_map.drivable_valid).shape[0]) and not holes.any()
    header["schema_version"] = 3  # a version-3 file must carry it
    arrays[HEADER_KEY] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    path.write_bytes(npz_bytes(arrays))
    with pytest.raises(SceneFileError, match="missing array 'road_map.drivable_is_hole'"):
        read_scene_shard(path)


def test_file_with_invalid_scene_is_refused_naming_the_file(tmp_path, one_scene):
    scene, meta = one_scene
    bad = _edit(scene, "ego.heading_rad", lambda a: a.__setitem__(0, 3 * math.pi))
    path = tmp_path / "bad.npz"
    write_scene_shard(path, stack_scenes([bad]), [meta])
    with pytest.raises(SceneFileError, match="bad.npz.*ego.heading_rad"):
        read_scene_shard(path)
