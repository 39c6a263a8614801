import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from drivemrp.cli import main
from drivemrp.sim.scene.files import list_scene_files, read_scene_shard
from tests.image_checks import assert_drawn_png


def _generate(out, *extra):
    return main(["scenes", "generate", "--num", "23", "--seed", "4", "--out", str(out), "--no-progress",
                 "--set", "scenes_per_file=5", *extra])


def _bytes(folder):
    return {path.name: path.read_bytes() for path in list_scene_files(folder)}


def test_generate_writes_valid_files_and_a_manifest(tmp_path, capsys):
    assert _generate(tmp_path / "run", "--workers", "2") == 0
    files = list_scene_files(tmp_path / "run")
    assert [f.name for f in files] == [f"scenes-{k:05d}.npz" for k in range(5)]
    shards = [read_scene_shard(path) for path in files]
    assert sum(len(s) for s in shards) == 23
    ids = [meta.scene_id for s in shards for meta in s.metas]
    assert ids == [f"procedural-s4-{i:07d}" for i in range(23)]
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["seed"] == 4 and manifest["num_scenes"] == 23
    assert "wrote 23 scenes in 5 files" in capsys.readouterr().out


def test_workers_resume_and_shards_give_identical_files(tmp_path, capsys):
    assert _generate(tmp_path / "one", "--workers", "1") == 0
    reference = _bytes(tmp_path / "one")
    assert _generate(tmp_path / "two", "--workers", "2") == 0
    assert _bytes(tmp_path / "two") == reference

    # Resume: a rerun writes nothing; a lost or truncated file is made again, identically.
    capsys.readouterr()
    assert _generate(tmp_path / "one") == 0
    assert "wrote 0 scenes in 0 files" in capsys.readouterr().out
    (tmp_path / "one" / "scenes-00002.npz").unlink()
    truncated = tmp_path / "one" / "scenes-00003.npz"
    truncated.write_bytes(truncated.read_bytes()[:100])
    assert _generate(tmp_path / "one") == 0
    assert "wrote 10 scenes in 2 files" in capsys.readouterr().out
    assert _bytes(tmp_path / "one") == reference

    # Two machines, one folder each half: the union is the single run.
    for index in range(2):
        assert _generate(tmp_path / "sharded", "--shard-index", str(index), "--num-shards", "2") == 0
    assert _bytes(tmp_path / "sharded") == reference


def test_rerun_with_another_seed_into_the_same_folder_is_refused(tmp_path, capsys):
    assert _generate(tmp_path / "run") == 0
    code = main(["scenes", "generate", "--num", "23", "--seed", "5", "--out", str(tmp_path / "run"),
                 "--no-progress", "--set", "scenes_per_file=5"])
    assert code == 2
    assert "made by another scene generation (differs in: seed)" in capsys.readouterr().err


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "drivemrp.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


@pytest.mark.parametrize("args, fragment", [
    (["scenes", "generate", "--num", "5", "--out", "{tmp}/x", "--set", "traffic.truck_probability=2"],
     "traffic.truck_probability"),
    (["scenes", "show", "{tmp}/missing.npz"], "missing.npz: scene file not found"),
    (["scenes", "generate", "--num", "0", "--out", "{tmp}/x"], "--num"),
    (["scenes", "generate", "--num", "5", "--out", "/proc/drivemrp-cannot-write"], "cannot write"),
])
def test_bad_input_is_one_line_without_traceback(tmp_path, args, fragment):
    result = _cli(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("drivemrp: error:"), result.stderr
    assert fragment in lines[0]
    assert "Traceback" not in result.stderr


def test_corrupt_file_is_named_and_debug_shows_the_traceback(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    result = _cli("scenes", "show", str(bad))
    assert result.returncode == 2 and str(bad) in result.stderr and "Traceback" not in result.stderr
    debug = _cli("--debug", "scenes", "show", str(bad))
    assert debug.returncode != 0 and "Traceback" in debug.stderr


def test_show_validate_and_stats(tmp_path, capsys):
    assert _generate(tmp_path / "run") == 0
    png = tmp_path / "preview.png"
    assert main(["scenes", "show", str(tmp_path / "run" / "scenes-00001.npz"), "--index", "2", "--out", str(png),
                 "--size", "400"]) == 0
    image = cv2.imread(str(png))
    assert image.shape == (400, 400, 3)
    assert main(["scenes", "validate", str(tmp_path / "run")]) == 0
    capsys.readouterr()
    assert main(["scenes", "stats", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "scenes: 23" in out and "nearest-neighbour distance" in out
    gallery = tmp_path / "gallery.png"
    assert main(["scenes", "gallery", str(tmp_path / "run"), "--out", str(gallery), "--per-type", "2"]) == 0
    assert_drawn_png(gallery, min_side_px=200)


def test_help_imports_no_stage(tmp_path):
    """Help stays quick because building the parser imports no stage (no wall-clock check here: tests assert
    correctness, the benchmarks time)."""
    code = ("import sys; from drivemrp.cli import build_parser; "
            "build_parser().format_help(); "
            "print(sorted(m for m in ('jax', 'torch', 'cv2', 'transformers', 'ray', 'fastapi') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "[]"
    for command in (["--help"], ["scenes", "generate", "--help"], ["scenes", "show", "--help"],
                    ["bench", "scenes", "--help"], ["config", "show", "--help"]):
        assert _cli(*command).returncode == 0


def test_no_simulator_module_imports_torch_or_ray():
    """Every module of the sim stage imported in a fresh interpreter: neither torch nor Ray comes with them (a
    module-level import anywhere in sim/ fails this; the full runs below, in the slow job, catch lazy ones)."""
    code = ("import importlib, pkgutil, sys; import drivemrp.sim as sim; "
            "names = [m.name for m in pkgutil.walk_packages(sim.__path__, 'drivemrp.sim.')]; "
            "[importlib.import_module(n) for n in names]; "
            "print(len(names), sorted(m for m in ('torch', 'ray', 'transformers') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "JAX_PLATFORMS": "cpu"})
    count, imported = result.stdout.strip().split(" ", 1)
    assert int(count) > 40 and imported == "[]", result.stderr


@pytest.mark.slow
def test_the_simulator_side_never_imports_torch(tmp_path):
    """Scene generation and the simulator itself (simulate: the kernel, the rules, the batch files)."""
    code = ("import sys; from drivemrp.cli import main; "
            f"main(['scenes', 'generate', '--num', '3', '--out', r'{tmp_path}/s', '--no-progress', '--workers', '1']); "
            f"code = main(['simulate', '--scenes', r'{tmp_path}/s', '--out', r'{tmp_path}/b', '--no-progress', "
            "'--scenes-per-batch', '3', '--set', 'categories.candidates_per_category=2']); "
            "print(code, 'torch' in sys.modules or 'ray' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert result.stdout.strip().splitlines()[-1] == "0 False", result.stderr   # neither torch nor Ray


def test_config_show_applies_overrides(capsys):
    assert main(["config", "show", "rules", "--set", "collision_margin_m=0.5"]) == 0
    assert "collision_margin_m: 0.5" in capsys.readouterr().out


def test_a_failing_scene_is_logged_and_skipped(tmp_path, monkeypatch):
    from drivemrp.sim.sources.procedural import generation_job as scene_generation_job
    from drivemrp.sim.sources.procedural import generator

    real = generator.generate_scene

    def flaky(config, seed, index):
        if index == 3:
            raise ValueError("synthetic failure for the test")
        return real(config, seed, index)

    monkeypatch.setattr(scene_generation_job, "generate_scene", flaky)
    assert _generate(tmp_path / "run", "--workers", "1") == 0
    errors = [json.loads(line) for line in (tmp_path / "run" / "errors.jsonl").read_text().splitlines()]
    assert [e["scene_id"] for e in errors] == ["procedural-s4-0000003"]
    shards = [read_scene_shard(p) for p in list_scene_files(tmp_path / "run")]
    assert sum(len(s) for s in shards) == 22
    assert np.all([m.scene_id != "procedural-s4-0000003" for s in shards for m in s.metas])


def test_simulate_writes_resumable_synth_files(tmp_path, capsys):
    from drivemrp.sim.synthesis.batch_files import read_synth_batch

    assert main(["scenes", "generate", "--num", "6", "--seed", "2", "--out", str(tmp_path / "scenes"),
                 "--no-progress", "--set", "scenes_per_file=3"]) == 0
    args = ["simulate", "--scenes", str(tmp_path / "scenes"), "--out", str(tmp_path / "synth"), "--no-progress",
            "--scenes-per-batch", "4", "--set", "categories.candidates_per_category=3",
            "--set", "rules.collision_margin_m=0.5"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "scenes: 6 in 2 files (0 already done" in out and "illegal_lane_change" in out
    first = tmp_path / "synth" / "synth-scenes-00000.npz"
    batch, header = read_synth_batch(first)
    assert header["rules"]["collision_margin_m"] == 0.5 and header["scene_file"] == "scenes-00000.npz"
    assert set(batch.scene_ids) <= {f"procedural-s2-{i:07d}" for i in range(3)}
    before = first.read_bytes()
    assert main(args) == 0
    assert "(2 already done" in capsys.readouterr().out
    assert first.read_bytes() == before
    assert main(["simulate", "--scenes", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2


def test_a_shard_with_no_whole_file_says_so_and_fails(tmp_path, capsys):
    code = main(["scenes", "generate", "--num", "40", "--out", str(tmp_path / "s"), "--no-progress",
                 "--shard-index", "2", "--num-shards", "4", "--workers", "1"])
    assert code == 1 and "use --set scenes_per_file=10" in capsys.readouterr().out


def test_scenes_show_refuses_a_negative_index(tmp_path, capsys):
    assert _generate(tmp_path / "run", "--workers", "1") == 0
    first = sorted((tmp_path / "run").glob("*.npz"))[0]
    assert main(["scenes", "show", str(first), "--index", "-1", "--out", str(tmp_path / "p.png")]) == 2
    assert "out of range" in capsys.readouterr().err and not (tmp_path / "p.png").exists()


def test_an_invalid_scene_is_logged_and_skipped_and_the_rest_written(tmp_path, monkeypatch):
    """The file's scenes are validated as one batch; one broken scene makes it fall back to scene by scene."""
    from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat
    from drivemrp.sim.sources.procedural import generation_job as scene_generation_job
    from drivemrp.sim.sources.procedural import generator

    real = generator.generate_scene

    def broken_at_5(config, seed, index):
        scene, meta = real(config, seed, index)
        if index == 5:
            flat = {k: np.array(v, copy=True) for k, v in scene_to_flat(scene).items()}
            flat["agents.agent_type"][0] = 99                      # no such AgentType
            scene = scene_from_flat(flat)
        return scene, meta

    monkeypatch.setattr(scene_generation_job, "generate_scene", broken_at_5)
    assert _generate(tmp_path / "run", "--workers", "1") == 0
    errors = [json.loads(line) for line in (tmp_path / "run" / "errors.jsonl").read_text().splitlines()]
    assert [e["scene_id"] for e in errors] == ["procedural-s4-0000005"]
    assert "agents.agent_type" in errors[0]["error"] and "AgentType" in errors[0]["error"]
    shards = [read_scene_shard(p) for p in list_scene_files(tmp_path / "run")]
    ids = [m.scene_id for s in shards for m in s.metas]
    assert len(ids) == 22 and "procedural-s4-0000005" not in ids


@pytest.mark.parametrize("field, value", [("agents.x_m", np.nan), ("agents.agent_type", 99),
                                          ("agents.heading_rad", 7.0), ("road_map.line_type", -3),
                                          ("camera.intrinsics", 0.0), ("agents.length_m", -1.0)])
def test_a_batch_validates_exactly_when_each_of_its_scenes_does(one_scene, field, value):
    """The generation job's shortcut: a stacked batch passes validation iff every scene in it passes."""
    from drivemrp.errors import SceneValidationError
    from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat, stack_scenes

    scene, _ = one_scene
    flat = {k: np.array(v, copy=True) for k, v in scene_to_flat(scene).items()}
    used = np.flatnonzero(flat["agents.valid"].any(-1))[0]
    if field == "camera.intrinsics":
        flat[field][0, 0] = value
    elif flat[field].ndim == 2:
        flat[field][used, -1] = value                               # a valid agent at its last step
    elif field.startswith("agents."):
        flat[field][used] = value
    else:
        flat[field][np.flatnonzero(flat["road_map.line_valid"])[0]] = value
    bad = scene_from_flat(flat)
    with pytest.raises(SceneValidationError):
        bad.validate()
    stack_scenes([scene, scene, scene]).validate()
    with pytest.raises(SceneValidationError, match=field.split(".")[0]):
        stack_scenes([scene, bad, scene]).validate()
