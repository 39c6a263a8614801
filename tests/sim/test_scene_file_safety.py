"""Scene files from elsewhere: unsafe or duplicate ids, escaping camera paths, one broken scene among many."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from drivemrp.errors import DriveMRPError, SceneFileError
from drivemrp.sim.scene.files import SceneSkippedError, read_scene_shard, scene_ids_of_files, write_scene_shard
from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat, stack_scenes
from tests.conftest import REPO_ROOT


def _write(path, pairs):
    write_scene_shard(path, stack_scenes([s for s, _ in pairs]), [m for _, m in pairs])


def _with_nan(scene):
    flat = scene_to_flat(scene)
    flat["ego.x_m"] = flat["ego.x_m"].copy()
    flat["ego.x_m"][0] = np.nan
    return scene_from_flat(flat)


def test_one_nan_scene_is_skipped_and_the_rest_of_the_file_kept(tmp_path, procedural_scenes):
    pairs = list(procedural_scenes[:5])
    pairs[2] = (_with_nan(pairs[2][0]), pairs[2][1])
    _write(tmp_path / "s.npz", pairs)
    shard = read_scene_shard(tmp_path / "s.npz")
    assert len(shard) == 4 and shard.num_in_file == 5
    assert [m.scene_id for m in shard.metas] == [pairs[k][1].scene_id for k in (0, 1, 3, 4)]
    (entry,) = shard.skipped
    assert entry["index"] == 2 and "ego.x_m" in entry["reason"] and "non-finite value nan" in entry["reason"]
    assert shard.scene_at_file_index(3)[1] == pairs[3][1]
    with pytest.raises(SceneSkippedError, match="scene 2 .* skipped: scene field 'ego.x_m'"):
        shard.scene_at_file_index(2)


@pytest.mark.parametrize("bad_id", ["../../../../escaped-0", "/tmp/escaped", "a/b", ".."])
def test_unsafe_scene_ids_are_skipped_with_the_rule(tmp_path, procedural_scenes, bad_id):
    pairs = list(procedural_scenes[:3])
    pairs[1] = (pairs[1][0], dataclasses.replace(pairs[1][1], scene_id=bad_id))
    _write(tmp_path / "s.npz", pairs)
    shard = read_scene_shard(tmp_path / "s.npz")
    assert len(shard) == 2 and "not a safe name" in shard.skipped[0]["reason"]


def test_escaping_camera_paths_and_duplicate_ids_in_one_file_are_skipped(tmp_path, procedural_scenes):
    pairs = list(procedural_scenes[:4])
    pairs[1] = (pairs[1][0], dataclasses.replace(pairs[1][1], camera_image_path="/etc/passwd"))
    pairs[2] = (pairs[2][0], dataclasses.replace(pairs[2][1], camera_image_path="../../x.jpg"))
    pairs[3] = (pairs[3][0], dataclasses.replace(pairs[3][1], scene_id=pairs[0][1].scene_id))
    _write(tmp_path / "s.npz", pairs)
    shard = read_scene_shard(tmp_path / "s.npz")
    reasons = [e["reason"] for e in shard.skipped]
    assert len(shard) == 1 and "camera_image_path '/etc/passwd'" in reasons[0] and "'../../x.jpg'" in reasons[1]
    assert "duplicate scene_id" in reasons[2]


def test_duplicate_ids_across_files_are_refused(tmp_path, procedural_scenes):
    _write(tmp_path / "a.npz", procedural_scenes[:3])
    _write(tmp_path / "b.npz", procedural_scenes[2:4])
    with pytest.raises(SceneFileError, match=r"b.npz: scene_id .* is also in .*a.npz"):
        scene_ids_of_files([tmp_path / "a.npz", tmp_path / "b.npz"])
    from drivemrp.render.scene_sources import FolderSource

    with pytest.raises(DriveMRPError, match="unique across a folder"):
        FolderSource(tmp_path)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "drivemrp.cli", *args], capture_output=True, text=True,
                          cwd=REPO_ROOT, env={"JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"})


def test_scenes_validate_names_each_bad_scene_and_fails(tmp_path, procedural_scenes):
    pairs = list(procedural_scenes[:3])
    pairs[0] = (pairs[0][0], dataclasses.replace(pairs[0][1], scene_id="../../escaped-0"))
    _write(tmp_path / "s.npz", pairs)
    result = _cli("scenes", "validate", str(tmp_path))
    assert result.returncode == 1
    assert "scene 0 ('../../escaped-0'): scene_id '../../escaped-0' is not a safe name" in result.stderr
    assert "2 valid scenes; 1 invalid scenes; 0 invalid files" in result.stdout


def test_scenes_validate_reports_a_truncated_file_once(tmp_path, procedural_scenes):
    _write(tmp_path / "good.npz", list(procedural_scenes[:2]))
    _write(tmp_path / "cut.npz", list(procedural_scenes[2:4]))
    whole = (tmp_path / "cut.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(whole[: len(whole) // 2])
    result = _cli("scenes", "validate", str(tmp_path))
    assert result.returncode == 1
    assert [line for line in result.stderr.splitlines() if "cut.npz" in line and line.startswith("invalid")] \
        and len([line for line in result.stderr.splitlines() if "cut.npz" in line]) == 1, result.stderr
    assert "2 valid scenes; 0 invalid scenes; 1 invalid files" in result.stdout


def test_synth_logs_a_truncated_scene_file_and_goes_on_with_the_others(tmp_path, procedural_scenes):
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import FolderSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    scenes_dir, out = tmp_path / "scenes", tmp_path / "out"
    scenes_dir.mkdir()
    _write(scenes_dir / "b-good.npz", list(procedural_scenes[:4]))
    _write(scenes_dir / "a-cut.npz", list(procedural_scenes[4:6]))
    whole = (scenes_dir / "a-cut.npz").read_bytes()
    (scenes_dir / "a-cut.npz").write_bytes(whole[: len(whole) // 2])   # the zip's directory is gone
    config = load_config(SynthConfig, None, ["dataset.num_samples=4", "dataset.work_units=1", "workers=1",
                                             "dataset.scenes_per_batch=4", "bev.width_px=96", "bev.height_px=96",
                                             "front_view.width_px=96",
                                             "simulator.categories.candidates_per_category=4"])
    run_synth(config, out, FolderSource(scenes_dir), progress=False)
    errors = [json.loads(line) for line in (out / "errors.jsonl").read_text().splitlines()]
    assert any(e["reason"] == "scene unreadable" and "a-cut.npz" in e["error"] for e in errors), errors
    assert (out / "train.jsonl").exists() and (out / "metadata.json").exists()


def test_synth_never_writes_outside_its_output_folder(tmp_path, procedural_scenes):
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import FolderSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    scenes_dir, out = tmp_path / "deep" / "er" / "scenes", tmp_path / "deep" / "er" / "out"
    scenes_dir.mkdir(parents=True)
    pairs = [(s, dataclasses.replace(m, scene_id=f"../../../../escaped-{i}" if i % 2 else m.scene_id))
             for i, (s, m) in enumerate(procedural_scenes[:6])]
    _write(scenes_dir / "s.npz", pairs)
    config = load_config(SynthConfig, None, ["dataset.num_samples=4", "dataset.work_units=1", "workers=1",
                                             "dataset.scenes_per_batch=4", "bev.width_px=96", "bev.height_px=96",
                                             "front_view.width_px=96",
                                             "simulator.categories.candidates_per_category=4"])
    run_synth(config, out, FolderSource(scenes_dir), progress=False)
    outside = [p for p in tmp_path.rglob("*") if out not in p.parents and p != out and scenes_dir not in p.parents
               and p not in (scenes_dir, scenes_dir.parent, scenes_dir.parent.parent)]
    assert outside == []
    errors = [json.loads(line) for line in (out / "errors.jsonl").read_text().splitlines()]
    assert sum(e["reason"] == "scene invalid" for e in errors) >= 1
    assert not [p for p in tmp_path.rglob("*escaped*")]
