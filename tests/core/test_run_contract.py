"""One run-folder contract: same fingerprint resumes, another is refused naming the keys; every job keeps it."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from drivemrp.cli import main
from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene.files import read_scene_shard, write_scene_shard
from drivemrp.run_contract import claim_run, differing_keys, sampled_file_digest


def test_claim_resumes_the_same_and_names_what_differs(tmp_path):
    record = tmp_path / "run.json"
    assert claim_run(record, {"config": {"a": 1, "b": [1, 2]}}, owner=tmp_path) is False
    assert claim_run(record, {"config": {"a": 1, "b": (1, 2)}}, owner=tmp_path) is True
    with pytest.raises(DriveMRPError, match=r"differs in: config.a, config.c\)"):
        claim_run(record, {"config": {"a": 2, "b": [1, 2], "c": 0}}, owner=tmp_path)


def test_differing_keys_are_dotted_leaves():
    assert differing_keys({"x": {"y": 1, "z": 2}}, {"x": {"y": 1, "z": 3}, "w": 0}) == ["w", "x.z"]


def test_the_sampled_digest_sees_appends_and_rewrites_of_the_ends(tmp_path):
    path = tmp_path / "big.db"
    path.write_bytes(b"a" * (9 << 20))
    before = sampled_file_digest(path)
    path.write_bytes(b"a" * (9 << 20) + b"x")
    assert sampled_file_digest(path) != before


@pytest.fixture(scope="module")
def scene_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("contract") / "scenes"
    assert main(["scenes", "generate", "--num", "4", "--seed", "3", "--out", str(folder), "--no-progress",
                 "--set", "scenes_per_file=2", "--workers", "1"]) == 0
    return folder


def _simulate(scenes, out, *extra):
    return main(["simulate", "--scenes", str(scenes), "--out", str(out), "--no-progress", "--scenes-per-batch", "2",
                 "--set", "categories.candidates_per_category=2", *extra])


def test_simulate_refuses_a_folder_made_with_other_rules_or_other_scenes(scene_folder, tmp_path, capsys):
    out = tmp_path / "synth"
    assert _simulate(scene_folder, out) == 0
    capsys.readouterr()
    assert _simulate(scene_folder, out, "--set", "rules.collision_margin_m=0.5") == 2
    assert "differs in: rules.collision_margin_m" in capsys.readouterr().err
    changed = tmp_path / "scenes"
    shutil.copytree(scene_folder, changed)
    first = sorted(changed.glob("*.npz"))[0]
    (changed / "other.npz").write_bytes(first.read_bytes())
    first.unlink()
    assert _simulate(changed, out) == 2
    assert "inputs." in capsys.readouterr().err


def test_simulate_fails_when_nothing_can_be_read(tmp_path, capsys):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "broken.npz").write_bytes(b"not a zip")
    assert _simulate(tmp_path / "scenes", tmp_path / "out") == 1
    assert "nothing simulated" in capsys.readouterr().out


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_synth_names_the_changed_scene_file_and_rebuilds_a_deleted_sample(scene_folder, tmp_path, capsys):
    scenes = tmp_path / "scenes"
    shutil.copytree(scene_folder, scenes)
    out = tmp_path / "ds"
    args = ["synth", "--out", str(out), "--source", "scenes", str(scenes), "--no-progress", "--num-samples", "3",
            "--workers", "1", "--set", "dataset.work_units=1", "--set", "bev.width_px=96", "--set",
            "bev.height_px=96", "--set", "front_view.width_px=96",
            "--set", "simulator.categories.candidates_per_category=3"]
    assert main(args) == 0
    record = json.loads((out / "test.jsonl").read_text().splitlines()[0]) if (out / "test.jsonl").read_text() \
        else json.loads(next(l for s in ("train", "val") for l in (out / f"{s}.jsonl").read_text().splitlines()))
    folder = out / record["images"][0].rsplit("/", 1)[0]
    before = (folder / "caption.txt").read_bytes()
    shutil.rmtree(folder)
    assert main(args) == 0
    assert (folder / "caption.txt").read_bytes() == before
    capsys.readouterr()
    victim = sorted(scenes.glob("*.npz"))[-1]
    shard = read_scene_shard(victim)  # same name and ids, other content
    write_scene_shard(victim, shard.scenes, [dataclasses.replace(m, location="elsewhere") for m in shard.metas])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"source.files.{victim.name}" in err and "workers" not in err
