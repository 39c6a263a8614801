import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivemrp.config import load_config
from drivemrp.errors import ConfigError, DriveMRPError
from drivemrp.render.sample_selection import (DRAWN, LATERAL_BALANCE_EDGES_M, MULTI_FLAG, SIDEWAYS_COLLISIONS,
                                              TRANSPLANTED, LateralBalance, label_quotas, multi_flag_budgets,
                                              select_scene_samples, sideways_collision_budget, split_for_log,
                                              transplant_budgets, unit_quotas)
from drivemrp.render.scene_sources import FolderSource, ProceduralSource
from drivemrp.dataset_format import SPLITS
from drivemrp.render.synth_config import SynthConfig
from drivemrp.render.dataset_assembly import merge_datasets
from drivemrp.render.synth_job import run_synth
from drivemrp.risk_labels import LABELS_IN_ORDER
from tests.conftest import REPO_ROOT

SMALL = ["dataset.num_samples=30", "dataset.work_units=3", "dataset.scenes_per_batch=4",
         "simulator.categories.candidates_per_category=6", "bev.width_px=128", "bev.height_px=128",
         "front_view.width_px=160", "workers=2"]


def small_config(*extra):
    return load_config(SynthConfig, None, SMALL + list(extra))


def tree_digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    config = small_config()
    summary = run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
    return out, summary


def test_dataset_layout_counts_and_splits(reference):
    out, summary = reference
    assert summary["num_samples"] == 30 and summary["complete"]
    metadata = json.loads((out / "metadata.json").read_text())
    totals = {name: sum(metadata["counts"][s][name] for s in SPLITS) for name in LABELS_IN_ORDER}
    assert totals == {name: 6 for name in LABELS_IN_ORDER}         # the balanced mix, exactly
    assert metadata["scene_sources"] == {s: ({"procedural": sum(metadata["counts"][s].values())}
                                             if sum(metadata["counts"][s].values()) else {}) for s in SPLITS}
    scenes_by_split = {}
    for split in SPLITS:
        lines = (out / f"{split}.jsonl").read_text().splitlines()
        for line in lines:
            record = json.loads(line)
            folder = out / split / record["id"]
            assert sorted(p.name for p in folder.iterdir()) == ["bev.png", "caption.txt", "front_view.png",
                                                                "trajectory.json"]
            trajectory = json.loads((folder / "trajectory.json").read_text())
            assert trajectory["label"] == record["label"] and trajectory["labels"][record["label"]]
            assert len(trajectory["trajectory"]["waypoints_m"]) == 30
            assert record["messages"][1]["content"][0]["text"] == (folder / "caption.txt").read_text()
            scenes_by_split.setdefault(trajectory["scene"]["log_name"], set()).add(split)
    assert all(len(splits) == 1 for splits in scenes_by_split.values())  # no scene in two splits
    # Transplanted twins: floor(2 x 0.67) = 1 per scene label in each of the 3 units (quota 2 per label), each a
    # path of another scene label whose scene is another one.
    records = [json.loads(p.read_text()) for p in out.glob("*/*/trajectory.json")]
    twins = [r for r in records if r["transplanted_from"]]
    assert sorted(r["label"] for r in twins) == sorted(["no_risk", "collision", "illegal_lane_change"] * 3)
    for r in twins:
        donor = r["transplanted_from"]
        assert donor["label"] != r["label"] and donor["label"] in ("no_risk", "collision", "illegal_lane_change")
        assert donor["scene_id"] != r["scene"]["scene_id"]
        assert int(r["id"].rsplit("--c", 1)[1]) >= 5 * 6   # numbered after the scene's 5 x 6 drawn candidates
    gallery = cv2.imread(str(out / "gallery.png"))
    # A grid of real thumbnails, not a blank canvas: wide, tall, and many colours in every row of tiles.
    assert gallery is not None and gallery.shape[0] >= 200 and gallery.shape[1] >= 400
    for band in np.array_split(gallery, 3, axis=0):
        assert len(np.unique(band.reshape(-1, 3), axis=0)) > 100
    assert not list(out.rglob(".tmp-*"))


def test_jsonl_loads_with_datasets_and_image_paths_resolve(reference):
    from datasets import load_dataset

    out, _ = reference
    files = {s: str(out / f"{s}.jsonl") for s in SPLITS if (out / f"{s}.jsonl").stat().st_size}
    data = load_dataset("json", data_files=files)
    assert sum(len(d) for d in data.values()) == 30
    for split in data:
        for row in data[split]:
            assert len(row["images"]) == 2 and all((out / p).is_file() for p in row["images"])
            assert [c["type"] for c in row["messages"][0]["content"]] == ["image", "image", "text"]
            assert row["messages"][1]["role"] == "assistant"


def test_llamafactory_export(reference):
    out, _ = reference
    folder = out / "llamafactory"
    info = json.loads((folder / "dataset_info.json").read_text())
    rows = [row for name in info for row in json.loads((folder / info[name]["file_name"]).read_text())]
    assert len(rows) == 30
    for row in rows:
        assert row["messages"][0]["content"].count("<image>") == len(row["images"])
        assert all((folder / p).resolve().is_file() for p in row["images"])


def test_the_eval_stage_reads_the_dataset(reference):
    from drivemrp.eval.dataset_split import read_split

    out, _ = reference
    split = next(s for s in SPLITS if (out / f"{s}.jsonl").stat().st_size)
    references = read_split(out, split)
    assert len(references) == len((out / f"{split}.jsonl").read_text().splitlines())


def test_rerun_resumes_and_changes_nothing(reference, tmp_path):
    """A rerun, with another worker count (a speed setting), writes nothing: not even run.json."""
    import dataclasses

    out, _ = reference
    before = tree_digest(out)
    config = dataclasses.replace(small_config(), workers=1)
    summary = run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
    assert summary["samples_written_now"] == 0
    assert tree_digest(out) == before


def test_one_worker_writes_the_same_bytes(reference, tmp_path):
    """Scenes are read and prepared in the worker pool (through shared raster slots): with one worker instead of
    two, every scene lands elsewhere and the dataset is still the same, byte for byte."""
    import dataclasses

    out, _ = reference
    config = dataclasses.replace(small_config(), workers=1)
    run_synth(config, tmp_path / "one", ProceduralSource(config.procedural, config.seed), progress=False)
    one, two = tree_digest(tmp_path / "one"), tree_digest(out)
    assert one.pop("run.json") != two.pop("run.json")   # it records the worker count, a speed setting
    assert one == two


def test_shards_merge_into_the_single_run(reference, tmp_path, capsys):
    out, _ = reference
    config = small_config()
    for index in range(2):
        run_synth(config, tmp_path / f"shard-{index}", ProceduralSource(config.procedural, config.seed),
                  shard_index=index, num_shards=2, progress=False)
    merged = tmp_path / "merged"
    # Through the CLI, as the README runs it: exit 0 and the same files; a missing shard is a one-line error.
    from drivemrp.cli import main

    assert main(["dataset", "merge", "--out", str(merged), str(tmp_path / "shard-0"), str(tmp_path / "shard-1")]) == 0
    assert tree_digest(merged) == tree_digest(out)
    assert main(["dataset", "merge", "--out", str(tmp_path / "partial"), str(tmp_path / "shard-0")]) == 2
    assert "units" in capsys.readouterr().err
    with pytest.raises(DriveMRPError, match="units"):
        merge_datasets(tmp_path / "partial", [tmp_path / "shard-0"])


def _synth_command(out: Path) -> list[str]:
    args = [sys.executable, "-m", "drivemrp.cli", "synth", "--out", str(out), "--no-progress"]
    for item in SMALL:
        args += ["--set", item]
    return args


@pytest.mark.slow   # a minute or so on the 2-core machine: the slow job (scripts/test.sh --slow)
def test_sigkill_at_random_moments_then_resume_gives_the_same_files(reference, tmp_path):
    out, _ = reference
    target = tmp_path / "killed"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    rng = random.Random(11)
    for _ in range(3):
        process = subprocess.Popen(_synth_command(target), cwd=REPO_ROOT, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(rng.uniform(2.0, 7.0))
        os.killpg(process.pid, signal.SIGKILL)       # the job and its render workers, mid-write
        process.wait()
        for split in SPLITS:
            for folder in (target / split).glob("*") if (target / split).exists() else []:
                if not folder.name.startswith(".tmp-"):
                    assert {"bev.png", "caption.txt", "trajectory.json", "front_view.png"} <= \
                        {p.name for p in folder.iterdir()}, folder
    finished = subprocess.run(_synth_command(target), cwd=REPO_ROOT, env=env, capture_output=True, text=True)
    assert finished.returncode == 0, finished.stderr
    assert tree_digest(target) == tree_digest(out)


def test_label_quotas_and_unit_quotas_add_up():
    shares = {"no_risk": 0.5, "collision": 0.3, "abnormal_acceleration": 0.2}
    quotas = label_quotas(101, shares)
    assert sum(quotas.values()) == 101 and quotas["abnormal_deceleration"] == 0
    units = [unit_quotas(quotas, u, 7) for u in range(7)]
    assert {name: sum(u[name] for u in units) for name in quotas} == quotas
    assert max(sum(u.values()) for u in units) - min(sum(u.values()) for u in units) <= 1


def test_splits_by_log_are_deterministic_and_follow_the_ratios():
    splits = [split_for_log(f"log-{i}", 0, (0.8, 0.1, 0.1)) for i in range(20000)]
    assert splits == [split_for_log(f"log-{i}", 0, (0.8, 0.1, 0.1)) for i in range(20000)]
    shares = {s: splits.count(s) / len(splits) for s in SPLITS}
    assert abs(shares["train"] - 0.8) < 0.01 and abs(shares["test"] - 0.1) < 0.01


def test_non_finite_trajectories_are_rejected_not_written():
    flags = np.zeros((3, 5), bool)
    flags[2, 1] = True
    arrays = {"label": np.array([0, 0, 1]), "candidate_index": np.array([0, 1, 2]), "flags": flags,
              "trajectory.x_m": np.array([[0.0, np.nan], [0.0, 1.0], [0.0, 1.0]])}
    remaining = {"no_risk": 5, "collision": 5}
    chosen, rejected = select_scene_samples(arrays, np.arange(3), remaining, cap=2)
    assert chosen == [1, 2] and rejected == {"non-finite trajectory": 1}
    assert remaining == {"no_risk": 4, "collision": 4}


def test_samples_whose_label_is_their_only_flag_are_selected_first():
    flags = np.zeros((3, 5), bool)
    flags[:, 1] = True                     # three collisions ...
    flags[0, 2] = flags[1, 4] = True       # ... the first two also speed up / cross a line
    arrays = {"label": np.array([1, 1, 1]), "candidate_index": np.array([0, 1, 2]), "flags": flags,
              "trajectory.x_m": np.zeros((3, 2))}
    chosen, _ = select_scene_samples(arrays, np.arange(3), {"collision": 1}, cap=2)
    assert chosen == [2]


def test_unwritable_output_and_bad_config_are_clear_errors(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    config = small_config()
    with pytest.raises(DriveMRPError, match="not writable"):
        run_synth(config, blocker / "dataset", ProceduralSource(config.procedural, 0), progress=False)
    with pytest.raises(ConfigError, match="dataset.*split_ratios.*sum to 1"):
        small_config("dataset.split_ratios=[0.5, 0.5, 0.5]")
    with pytest.raises(ConfigError, match="label_mix"):
        small_config("dataset.label_mix={crash: 1.0}")
    with pytest.raises(DriveMRPError, match="another config"):
        out = tmp_path / "a"
        run_synth(small_config("dataset.num_samples=3", "dataset.work_units=1"), out,
                  ProceduralSource(config.procedural, 0), progress=False)
        run_synth(small_config("dataset.num_samples=4", "dataset.work_units=1"), out,
                  ProceduralSource(config.procedural, 0), progress=False)


def _scene_folder_with_images(folder: Path, procedural_scenes, *, missing: set[int]):
    import dataclasses

    import cv2

    from drivemrp.sim.scene.model import stack_scenes
    from drivemrp.sim.scene.files import write_scene_shard

    pairs = procedural_scenes[:4]
    metas = []
    for k, (_, meta) in enumerate(pairs):
        image_path = f"images/{meta.scene_id}.jpg"
        if k not in missing:
            (folder / "images").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(folder / image_path), np.full((1080, 1920, 3), 90, np.uint8))
        metas.append(dataclasses.replace(meta, camera_image_path=image_path, source="test"))
    write_scene_shard(folder / "scenes-00000.npz", stack_scenes([s for s, _ in pairs]), metas)


def test_missing_camera_images_skip_or_write_without_front_view(tmp_path, procedural_scenes):
    folder = tmp_path / "scenes"
    folder.mkdir()
    _scene_folder_with_images(folder, procedural_scenes, missing={0, 1, 2, 3})
    extra = ["dataset.num_samples=5", "dataset.work_units=1"]
    summary = run_synth(small_config(*extra), tmp_path / "skip", FolderSource(folder), progress=False)
    assert summary["num_samples"] == 0
    errors = [json.loads(line) for line in (tmp_path / "skip" / "errors.jsonl").read_text().splitlines()]
    assert len(errors) == 4 and all(e["reason"] == "camera image missing" for e in errors)
    summary = run_synth(small_config(*extra, "dataset.missing_camera_image=no_front_view"), tmp_path / "nofront",
                        FolderSource(folder), progress=False)
    assert summary["num_samples"] == 5
    metadata = json.loads((tmp_path / "nofront" / "metadata.json").read_text())
    assert metadata["samples_without_front_view"] == 5
    lines = [line for split in SPLITS for line in (tmp_path / "nofront" / f"{split}.jsonl").read_text().splitlines()]
    assert len(lines) == 5
    for record in map(json.loads, lines):
        assert len(record["images"]) == 1 and [c["type"] for c in record["messages"][0]["content"]] == ["image", "text"]
    summary = run_synth(small_config(*extra, "dataset.missing_camera_image=synthetic"), tmp_path / "synthetic",
                        FolderSource(folder), progress=False)
    assert summary["num_samples"] == 5
    metadata = json.loads((tmp_path / "synthetic" / "metadata.json").read_text())
    assert metadata["samples_without_front_view"] == 0 and not (tmp_path / "synthetic" / "errors.jsonl").read_text()
    front = cv2.imread(str(next((tmp_path / "synthetic").rglob("front_view.png"))))
    # The synthetic view: sky above the horizon (blue over red in BGR), not the missing photo.
    assert front[2, :, 0].mean() > front[2, :, 2].mean() + 40


def test_scenes_recorded_without_a_camera_get_the_standard_one_unless_turned_off(tmp_path, procedural_scenes):
    from drivemrp.sim.scene.files import write_scene_shard
    from drivemrp.sim.scene.front_camera import standard_front_camera
    from drivemrp.sim.scene.model import stack_scenes

    # CommonRoad and Argoverse 2 forecasting scenes have no camera: procedural scenes with theirs taken away.
    folder = tmp_path / "scenes"
    folder.mkdir()
    pairs = procedural_scenes[:4]
    bare = [scene.replace(camera=scene.camera.replace(present=np.asarray(False),
                                                      intrinsics=np.zeros_like(scene.camera.intrinsics)))
            for scene, _ in pairs]
    write_scene_shard(folder / "scenes-00000.npz", stack_scenes(bare), [meta for _, meta in pairs])
    extra = ["dataset.num_samples=5", "dataset.work_units=1"]
    run_synth(small_config(*extra), tmp_path / "virtual", FolderSource(folder), progress=False)
    standard = standard_front_camera()
    samples = [p.parent for p in (tmp_path / "virtual").rglob("trajectory.json")]
    assert len(samples) == 5
    for sample in samples:
        assert (sample / "front_view.png").is_file()
        camera = json.loads((sample / "trajectory.json").read_text())["camera"]
        np.testing.assert_allclose(camera["intrinsics"], np.asarray(standard.intrinsics), atol=1e-3)
        np.testing.assert_allclose(camera["camera_from_ego"], np.asarray(standard.camera_from_ego), atol=1e-5)
    front = cv2.imread(str(samples[0] / "front_view.png"))
    assert front.shape[:2] == (90, 160)   # the standard camera's 16:9 at front_view.width_px
    run_synth(small_config(*extra, "front_view.virtual_camera=false"), tmp_path / "bev-only", FolderSource(folder),
              progress=False)
    metadata = json.loads((tmp_path / "bev-only" / "metadata.json").read_text())
    assert metadata["samples_without_front_view"] == 5
    assert not list((tmp_path / "bev-only").rglob("front_view.png"))


def test_real_camera_images_are_drawn_on(tmp_path, procedural_scenes):
    folder = tmp_path / "scenes"
    folder.mkdir()
    _scene_folder_with_images(folder, procedural_scenes, missing=set())
    out = tmp_path / "real"
    run_synth(small_config("dataset.num_samples=5", "dataset.work_units=1"), out, FolderSource(folder),
              progress=False)
    import cv2

    front = cv2.imread(str(next(out.rglob("front_view.png"))))
    # The flat grey photo (90) shows through wherever the ribbon is not: no synthetic sky or road.
    assert (np.abs(front.astype(int) - 90).max(-1) <= 2).mean() > 0.5


def test_unreachable_caption_endpoint_falls_back_and_is_counted(tmp_path):
    config = small_config("dataset.num_samples=4", "dataset.work_units=1", "caption_llm.url=http://127.0.0.1:9/v1",
                          "caption_llm.retries=0", "caption_llm.timeout_s=1")
    summary = run_synth(config, tmp_path / "ds", ProceduralSource(config.procedural, 0), progress=False)
    metadata = json.loads((tmp_path / "ds" / "metadata.json").read_text())
    assert metadata["caption_sources"] == {"template-fallback": 4}
    from drivemrp.render.dataset_assembly import summary_lines

    said = [line for line in summary_lines(summary) if line.startswith("caption LLM")]
    assert said == ["caption LLM: 4 of 4 captions fell back to the template (every one: is the endpoint reachable?)"]


def test_the_verdict_analysis_setting_reaches_the_written_captions(tmp_path):
    config = small_config("dataset.num_samples=4", "dataset.work_units=1", "dataset.caption_analysis=verdicts")
    run_synth(config, tmp_path / "ds", ProceduralSource(config.procedural, 0), progress=False)
    captions = [p.read_text() for p in sorted((tmp_path / "ds").glob("*/*/caption.txt"))]
    assert len(captions) == 4
    for caption in captions:   # the verdict style always says whether the plan hits anyone
        analysis = caption.split("#Trajectory analysis:")[1].split("#Trajectory risk:")[0]
        assert any(words in analysis for words in ("stays clear of every road user", "It runs into", "touches it"))
    # The bench's agreement reads the verdicts back: answers that are the reference captions agree on every fact.
    from drivemrp.vlm.inputs import InputConfig
    from drivemrp.experiments.learnability_bench import split_verdict_agreement

    split = next(name for name in SPLITS if (tmp_path / "ds" / f"{name}.jsonl").read_text().strip())
    rows = [json.loads(line) for line in (tmp_path / "ds" / f"{split}.jsonl").read_text().splitlines()]
    answers = tmp_path / "answers.jsonl"
    answers.write_text("".join(json.dumps({"id": r["id"], "text": r["messages"][1]["content"][0]["text"]}) + "\n"
                               for r in rows))
    agreement = split_verdict_agreement(answers, tmp_path / "ds", InputConfig(), split)
    assert agreement["contact"]["samples"] == len(rows)
    assert all(fact["model"] == 1.0 for fact in agreement.values())


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_a_full_disk_stops_the_worker_and_leaves_no_partial_folder(tmp_path, procedural_scenes, monkeypatch):
    import contextlib
    import errno

    from drivemrp.render import sample_writer
    from drivemrp.sim.scene.model import index_scene, stack_scenes
    from drivemrp.sim.synthesis.kernel import synthesize

    config = small_config()
    scene, meta = procedural_scenes[0]
    batch = synthesize(stack_scenes([scene]), config.simulator, config.rules, seed=0, scene_ids=[meta.scene_id])
    task = sample_writer.SceneTask(scene=index_scene(stack_scenes([scene]), 0), meta=meta, split="train",
                                   sample_ids=["a", "b"], samples=[batch.sample(r) for r in range(2)],
                                   future_time_s=batch.future_time_s,
                                   front_view=True, image_path=None)
    sample_writer.init_worker(config, str(tmp_path))

    @contextlib.contextmanager
    def full_disk(path):
        tmp = path.parent / ".tmp-x"
        tmp.mkdir(parents=True)
        try:
            yield tmp
            raise OSError(errno.ENOSPC, "No space left on device")
        finally:
            import shutil

            shutil.rmtree(tmp)

    monkeypatch.setattr(sample_writer, "atomic_directory", full_disk)
    with pytest.raises(OSError, match="No space"):
        sample_writer.render_scene_task(task)
    assert list((tmp_path / "train").iterdir()) == []
    monkeypatch.undo()
    results = sample_writer.render_scene_task(task)          # space again: the same task writes both samples
    assert [r["id"] for r in results] == ["a", "b"]


def test_units_are_sized_from_a_small_scene_folder(tmp_path, procedural_scenes):
    from drivemrp.render.synth_job import effective_work_units
    from drivemrp.sim.scene.files import write_scene_shard
    from drivemrp.sim.scene.model import stack_scenes

    folder = tmp_path / "scenes"
    folder.mkdir()
    pairs = procedural_scenes[:6]
    write_scene_shard(folder / "s.npz", stack_scenes([s for s, _ in pairs]), [m for _, m in pairs])
    source = FolderSource(folder)
    config = small_config("dataset.num_samples=10", "dataset.work_units=16")
    assert effective_work_units(config, source) == 1
    assert effective_work_units(small_config("dataset.min_scenes_per_unit=2"), source) == 3
    assert effective_work_units(config, ProceduralSource(config.procedural, 0)) == 16
    summary = run_synth(config, tmp_path / "ds", source, progress=False)
    assert summary["complete"] and summary["num_samples"] >= 6   # 16 units of 0-1 scenes made almost none


def test_no_risk_that_moves_sideways_and_collisions_that_keep_lane_are_selected_first():
    arrays = {"label": np.array([0, 0, 1, 1]), "candidate_index": np.array([0, 1, 2, 3]),
              "flags": np.array([[1, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 1, 0, 0, 0]], bool),
              "feature.max_lateral_offset_m": np.array([0.1, 3.0, 3.2, 0.2]), "trajectory.x_m": np.zeros((4, 2))}
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"no_risk": 1, "collision": 1}, cap=2)
    assert chosen == [1, 3]


def test_sideways_collisions_stop_at_their_budget():
    """Four collisions in a scene, three of them sideways: with a budget of one sideways collision the in-lane
    one and the first sideways one are taken, the budget is spent, and a later scene gets in-lane ones only."""
    lateral = np.array([2.0, 0.3, 1.5, 4.0])
    arrays = {"label": np.ones(4, int), "candidate_index": np.arange(4), "flags": np.eye(5, dtype=bool)[[1, 1, 1, 1]],
              "feature.max_lateral_offset_m": lateral, "trajectory.x_m": np.zeros((4, 2))}
    remaining = {"collision": 10, SIDEWAYS_COLLISIONS: 1}
    chosen, _ = select_scene_samples(arrays, np.arange(4), remaining, cap=3)
    assert chosen == [0, 1] and remaining == {"collision": 8, SIDEWAYS_COLLISIONS: 0}
    chosen, _ = select_scene_samples(arrays, np.arange(4), remaining, cap=3)
    assert chosen == [1] and remaining == {"collision": 7, SIDEWAYS_COLLISIONS: 0}
    # Without the budget key nothing is capped (the share 1.0 setting).
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"collision": 10}, cap=3)
    assert chosen == [0, 1, 2]
    assert sideways_collision_budget({"collision": 75}, 0.5) == 37
    assert sideways_collision_budget({"collision": 75}, 1.0) == 75


def test_collisions_with_another_flag_stop_at_their_budget():
    """Four collisions in a scene, two of them also crossing a line or speeding up: with a budget of one such
    sample the two single-flag ones and the first of the others are taken, and a later scene gets single-flag
    ones only. The budget is 1 - min_single_flag_share of each risky label's quota; no-risk has none."""
    flags = np.zeros((4, 5), bool)
    flags[:, 1] = True
    flags[1, 4] = flags[2, 2] = True               # + illegal lane change; + abnormal acceleration
    arrays = {"label": np.ones(4, int), "candidate_index": np.arange(4), "flags": flags,
              "feature.max_lateral_offset_m": np.zeros(4), "trajectory.x_m": np.zeros((4, 2))}
    remaining = {"collision": 10, MULTI_FLAG + "collision": 1}
    chosen, _ = select_scene_samples(arrays, np.arange(4), remaining, cap=4)
    assert chosen == [0, 1, 3] and remaining == {"collision": 7, MULTI_FLAG + "collision": 0}
    chosen, _ = select_scene_samples(arrays, np.arange(4), remaining, cap=4)
    assert chosen == [0, 3] and remaining == {"collision": 5, MULTI_FLAG + "collision": 0}
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"collision": 10}, cap=4)
    assert chosen == [0, 1, 2, 3]                   # no budget key: nothing held back (the share-0 setting)
    budgets = multi_flag_budgets({"no_risk": 10, "collision": 10, "illegal_lane_change": 7}, 0.7)
    assert budgets[MULTI_FLAG + "collision"] == 3 and budgets[MULTI_FLAG + "illegal_lane_change"] == 2
    assert MULTI_FLAG + "no_risk" not in budgets and multi_flag_budgets({"collision": 10}, 0.0)[
        MULTI_FLAG + "collision"] == 10


@pytest.mark.slow   # two synth runs, about 20 s: the slow job (scripts/test.sh --slow)
def test_a_synth_run_keeps_each_risky_label_mostly_single_flag(tmp_path):
    """Through synth, read back from the samples' trajectory.json: with the floor at 0.7 each risky label's
    samples carry its flag alone at least 0.7 of the time, where the same scenes without a floor give fewer
    single-flag collisions."""
    shares = {}
    for floor in (0.0, 0.7):
        config = small_config("dataset.num_samples=60", "dataset.work_units=1",
                              f"dataset.min_single_flag_share={floor}")
        run_synth(config, tmp_path / f"ds{floor}", ProceduralSource(config.procedural, 0), progress=False)
        records = [json.loads(p.read_text()) for p in (tmp_path / f"ds{floor}").glob("*/*/trajectory.json")]
        single = {}
        for label in ("collision", "abnormal_acceleration", "abnormal_deceleration", "illegal_lane_change"):
            mine = [r for r in records if r["label"] == label]
            single[label] = np.mean([[k for k, v in r["labels"].items() if v] == [label] for r in mine])
        shares[floor] = single
    assert min(shares[0.7].values()) >= 0.7 and shares[0.0]["collision"] < 0.7, shares


def test_transplanted_twins_fill_their_share_and_drawn_paths_the_rest():
    """Rows 0-2 drawn here; 3-5 transplanted collision paths and 6-7 lane changes', all no risk here. A quota of
    10 at share 0.3: 3 twins and 7 drawn. Twins come first while their budget lasts, twins and drawn paths each
    within their own per-scene cap."""
    arrays = {"label": np.zeros(8, int), "candidate_index": np.arange(8), "flags": np.eye(5, dtype=bool)[[0] * 8],
              "feature.max_lateral_offset_m": np.zeros(8), "trajectory.x_m": np.zeros((8, 2))}
    donor = np.array([-1, -1, -1, 1, 1, 1, 4, 4])
    twins, drawn = TRANSPLANTED + "no_risk", DRAWN + "no_risk"
    remaining = {"no_risk": 10, **transplant_budgets({"no_risk": 10}, [0, 1, 4], 0.3)}
    assert {k: remaining[k] for k in ("no_risk", twins, drawn)} == {"no_risk": 10, twins: 3, drawn: 7}
    assert remaining[TRANSPLANTED + "collision"] == 0 and remaining[DRAWN + "collision"] == 0
    chosen, _ = select_scene_samples(arrays, np.arange(8), remaining, cap=2, donor_label=donor, transplant_cap=2)
    assert chosen == [0, 1, 3, 4]
    assert (remaining["no_risk"], remaining[twins], remaining[drawn]) == (6, 1, 5)
    chosen, _ = select_scene_samples(arrays, np.arange(8), remaining, cap=2, donor_label=donor, transplant_cap=2)
    assert chosen == [0, 1, 3] and remaining[twins] == 0
    # A spent drawn budget takes twins only; no budget key takes no twins at all (the share-0 setting).
    remaining = {"no_risk": 5, twins: 5, drawn: 0}
    chosen, _ = select_scene_samples(arrays, np.arange(8), remaining, cap=2, donor_label=donor, transplant_cap=4)
    assert chosen == [3, 4, 5, 6] and remaining["no_risk"] == 1
    chosen, _ = select_scene_samples(arrays, np.arange(8), {"no_risk": 5}, cap=2, donor_label=donor)
    assert chosen == [0, 1]


@pytest.mark.slow   # two synth runs, about 20 s: the slow job (scripts/test.sh --slow)
def test_a_synth_run_keeps_sideways_collisions_within_the_share(tmp_path):
    """Through synth, read back from the samples' trajectory.json: with no sideways budget every collision keeps
    its lane, where the uncapped run of the same scenes has sideways ones."""
    counts = {}
    for share in (0.0, 1.0):
        config = small_config("dataset.num_samples=40", "dataset.work_units=2",
                              "dataset.label_mix={collision: 1.0, no_risk: 1.0}",
                              f"dataset.max_sideways_collision_share={share}")
        run_synth(config, tmp_path / f"ds{share}", ProceduralSource(config.procedural, 0), progress=False)
        records = [json.loads(p.read_text())
                   for p in (tmp_path / f"ds{share}").glob("*/*--collision--*/trajectory.json")]
        assert len(records) == 20
        counts[share] = sum(abs(r["features"]["max_lateral_offset_m"]) > 1.0 for r in records)
    assert counts[0.0] == 0 and counts[1.0] > 0, counts


def test_a_log_of_many_scenes_lies_in_one_split(tmp_path, procedural_scenes):
    """Splits are by log, not by scene: 24 scenes in 6 logs of 4 (procedural scenes are one log each, where
    the two readings agree). Every log's samples share a split, and logs spread over the splits."""
    import dataclasses

    from drivemrp.sim.scene.files import write_scene_shard
    from drivemrp.sim.scene.model import stack_scenes

    pairs = procedural_scenes[:24]
    metas = [dataclasses.replace(meta, log_name=f"log-{k // 4}", source="test") for k, (_, meta) in enumerate(pairs)]
    folder = tmp_path / "scenes"
    folder.mkdir()
    write_scene_shard(folder / "scenes-00000.npz", stack_scenes([s for s, _ in pairs]), metas)
    out = tmp_path / "by-log"
    run_synth(small_config("dataset.num_samples=36", "dataset.split_ratios=[0.4, 0.3, 0.3]",
                           "dataset.missing_camera_image=no_front_view"), out, FolderSource(folder), progress=False)
    splits_of_log, scenes_of_log = {}, {}
    for split in SPLITS:
        for line in (out / f"{split}.jsonl").read_text().splitlines():
            trajectory = json.loads((out / split / json.loads(line)["id"] / "trajectory.json").read_text())
            log = trajectory["scene"]["log_name"]
            splits_of_log.setdefault(log, set()).add(split)
            scenes_of_log.setdefault(log, set()).add(trajectory["scene"]["scene_id"])
    assert all(len(splits) == 1 for splits in splits_of_log.values()), splits_of_log
    assert len({next(iter(s)) for s in splits_of_log.values()}) >= 2          # the logs do spread
    assert max(len(scenes) for scenes in scenes_of_log.values()) >= 3          # and a log holds several scenes
    assert {split_for_log(log, 0, (0.4, 0.3, 0.3)) for log in splits_of_log} == \
        {next(iter(s)) for s in splits_of_log.values()}


def test_each_record_carries_the_label_its_path_gets_at_constant_velocity(reference, tmp_path):
    """With dataset.foreseeability=record, recomputed scene by scene (its own prepare, no batch, no padding) from
    the regenerated procedural scene and the record's own flags; none (the default) records nothing."""
    from drivemrp.risk_labels import RiskLabel
    from drivemrp.sim.scene.model import stack_scenes
    from drivemrp.sim.scoring.foresight import collisions_at_constant_velocity, label_with_collision
    from drivemrp.sim.sources.procedural.generator import generate_scene
    from drivemrp.sim.synthesis.prepare import prepare_scenes

    out, _ = reference
    assert all(json.loads(p.read_text())["label_at_constant_velocity"] is None for p in out.glob("*/*/trajectory.json"))
    config = small_config("dataset.foreseeability=record")
    run_synth(config, tmp_path / "ds", ProceduralSource(config.procedural, config.seed), progress=False)
    records = [json.loads(p.read_text()) for p in sorted((tmp_path / "ds").glob("*/*/trajectory.json"))]
    assert len(records) == 30
    for record in records:
        scene, _ = generate_scene(config.procedural, config.seed, int(record["scene"]["scene_id"].rsplit("-", 1)[1]))
        batch = stack_scenes([scene])
        path = np.asarray(record["trajectory"]["waypoints_m"])
        collides = collisions_at_constant_velocity(batch, prepare_scenes(batch, config.simulator, config.rules),
                                                   np.asarray(record["trajectory"]["t_s"]), path[None, None, :, 0],
                                                   path[None, None, :, 1], rules=config.rules, config=config.simulator)
        flags = np.array([record["labels"][LABELS_IN_ORDER[k]] for k in range(5)])
        assert [k for k in RiskLabel] == list(range(5)) and LABELS_IN_ORDER[int(RiskLabel.COLLISION)] == "collision"
        label = label_with_collision(flags, collides[0, 0])
        assert LABELS_IN_ORDER[int(label)] == record["label_at_constant_velocity"], record["id"]


def test_foreseeability_only_keeps_the_samples_a_picture_of_t0_can_tell(tmp_path):
    mismatches = {}
    for mode in ("record", "only"):
        config = small_config("dataset.num_samples=40", "dataset.work_units=2",
                              "dataset.label_mix={collision: 1.0, no_risk: 1.0}", f"dataset.foreseeability={mode}")
        run_synth(config, tmp_path / mode, ProceduralSource(config.procedural, 0), progress=False)
        records = [json.loads(p.read_text()) for p in (tmp_path / mode).glob("*/*/trajectory.json")]
        assert len(records) == 40
        mismatches[mode] = sum(r["label_at_constant_velocity"] != r["label"] for r in records)
    assert mismatches["only"] == 0 and mismatches["record"] > 0, mismatches


def _lateral_rows(labels, offsets_m):
    """Selection arrays whose paths reach ``offsets_m`` sideways (ego frame) and end there."""
    labels, offsets = np.asarray(labels), np.asarray(offsets_m, float)
    steps = np.linspace(0.0, 1.0, 5)
    return {"label": labels, "candidate_index": np.arange(len(labels)),
            "flags": np.eye(5, dtype=bool)[labels], "feature.max_lateral_offset_m": offsets,
            "trajectory.x_m": np.zeros((len(labels), 5)), "trajectory.y_m": -offsets[:, None] * steps}


def test_the_lateral_balance_takes_the_offset_a_label_lacks():
    """Collisions so far all kept their lane while no-risk samples moved 3 m over: a scene offering each label
    an in-lane and a 3.2 m path gives the collision the 3.2 m one and the no-risk sample the in-lane one; the
    counts then hold what was taken. Without a balance the fixed preference takes the opposite."""
    balance = LateralBalance([0, 1, 4])
    balance.add(0, np.full(20, 3.1))
    balance.add(1, np.full(20, 0.2))
    balance.add(4, np.r_[np.full(10, 3.1), np.full(10, 0.2)])
    arrays = _lateral_rows([0, 0, 1, 1], [0.2, 3.2, 0.2, 3.2])
    before = balance.counts.copy()
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"no_risk": 1, "collision": 1}, cap=2, balance=balance)
    assert chosen == [0, 3]
    added = balance.counts - before
    assert added[0, balance.bins([0.2])[0]] == 1 and added[1, balance.bins([3.2])[0]] == 1 and added.sum() == 2
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"no_risk": 1, "collision": 1}, cap=2)
    assert chosen == [1, 2]
    # A label counted but not ranked keeps the fixed preference (collisions in lane first) and is still counted.
    counted = LateralBalance([0, 1, 4], ranked=[0, 4])
    counted.add(1, np.full(20, 0.2))
    chosen, _ = select_scene_samples(arrays, np.arange(4), {"collision": 1}, cap=2, balance=counted)
    assert chosen == [2] and counted.counts[1].sum() == 21
    # The offset read is the largest |y| of the path as drawn, not its end or sign.
    read = np.abs(arrays["trajectory.y_m"]).max(-1)
    assert balance.bins(read).tolist() == balance.bins([0.2, 3.2, 0.2, 3.2]).tolist()


def test_the_lateral_balance_draws_the_labels_offset_histograms_together():
    """Many scenes, each offering every scene label six paths whose offsets follow that label's own habit
    (collisions mostly in lane, illegal changes far over, no risk in between) plus a few of any offset: the
    labels' chosen histograms end much nearer one another with the balance than in candidate order (total
    variation distance, the largest over label pairs), and a depth-3 decision tree (scikit-learn) on the offset
    alone reads the label less well."""
    from sklearn.tree import DecisionTreeClassifier

    rng = np.random.default_rng(0)
    habit = {0: (2.8, 0.6), 1: (0.4, 0.4), 4: (3.8, 0.6)}

    def scene_rows():
        labels, offsets = [], []
        for label, (mean, spread) in habit.items():
            own = np.abs(rng.normal(mean, spread, 6))
            any_offset = rng.uniform(0.0, 5.0, 2)
            labels += [label] * 8
            offsets += list(rng.permutation(np.r_[own, any_offset]))
        return _lateral_rows(labels, offsets)

    def run(balance):
        taken = {label: [] for label in habit}
        for _ in range(300):
            arrays = scene_rows()
            remaining = {"no_risk": 1, "collision": 1, "illegal_lane_change": 1}
            for row in select_scene_samples(arrays, np.arange(24), remaining, cap=1, balance=balance)[0]:
                taken[int(arrays["label"][row])].append(float(arrays["feature.max_lateral_offset_m"][row]))
        edges = np.r_[0.0, LATERAL_BALANCE_EDGES_M, np.inf]
        shares = {k: np.histogram(v, edges)[0] / len(v) for k, v in taken.items()}
        distance = max(0.5 * np.abs(shares[a] - shares[b]).sum() for a in habit for b in habit if a < b)
        x = np.concatenate([v for v in taken.values()])[:, None]
        y = np.concatenate([[k] * len(v) for k, v in taken.items()])
        tree_accuracy = DecisionTreeClassifier(max_depth=3, random_state=0).fit(x, y).score(x, y)
        return distance, tree_accuracy

    plain_distance, plain_accuracy = run(None)
    balanced_distance, balanced_accuracy = run(LateralBalance(list(habit)))
    assert plain_distance > 0.6 and plain_accuracy > 0.75
    assert balanced_distance < 0.5 * plain_distance, (balanced_distance, plain_distance)
    assert balanced_accuracy < plain_accuracy - 0.15, (balanced_accuracy, plain_accuracy)


def test_a_second_run_on_a_folder_in_use_is_refused(tmp_path):
    """Two runs in one folder would clear each other's half-written samples (found running two by mistake:
    1,646 of 5,000 samples logged as errors); the second is refused, naming the folder, and the folder is free
    again once the first ends."""
    from drivemrp.render.run_folder import run_folder_lock

    config = small_config("dataset.num_samples=10")
    out = tmp_path / "busy"
    with run_folder_lock(out):   # another descriptor: flock excludes it as it would another process
        with pytest.raises(DriveMRPError, match="another synth run is writing this dataset"):
            run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
        assert not (out / "run.json").exists()
    summary = run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
    assert summary["num_samples"] == 10
    assert not any(p.name.endswith(".lock") for p in out.rglob("*"))
