"""``drivemrp score`` on a planner-style candidate file: JSONL and Parquet (wide and long), bad records named
by file and line while the rest is scored, labels as the rules give them, and the frame conversion."""

import json
import math

import numpy as np
import pytest

from drivemrp.cli import main
from drivemrp.config import load_config
from drivemrp.sim.scoring.candidate_files import Candidate, read_candidates, to_ego_frame
from drivemrp.sim.synthesis.config import SimulatorConfig


@pytest.fixture(scope="module")
def planner_run(tmp_path_factory):
    """Scene files of 4 procedural scenes and, per scene, 6 of the simulator's candidates as a planner's file."""
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.files import read_scene_shard
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
    from drivemrp.sim.sources.procedural.generation_job import generate_scene_files
    from drivemrp.sim.synthesis.kernel import synthesize

    root = tmp_path_factory.mktemp("score")
    generate_scene_files(ProceduralSceneConfig(), num_scenes=4, seed=3, out_dir=root / "scenes", workers=1,
                         shard_index=0, num_shards=1, progress=False)
    shard = read_scene_shard(next((root / "scenes").glob("*.npz")))
    scenes = shard.scenes
    ids = [m.scene_id for m in shard.metas]
    config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=4"])
    batch = synthesize(scenes, config, RulesConfig(), seed=1, scene_ids=ids)
    records, expected = [], {}
    per_scene: dict[str, int] = {}
    for row in range(len(batch)):
        scene_id = batch.scene_ids[row]
        if per_scene.get(scene_id, 0) >= 6:
            continue
        per_scene[scene_id] = per_scene.get(scene_id, 0) + 1
        a = batch.arrays
        record = {"scene_id": scene_id, "candidate_id": f"plan{row}",
                  "t_s": [round(float(t), 3) for t in batch.future_time_s],
                  "x_m": a["trajectory.x_m"][row].tolist(), "y_m": a["trajectory.y_m"][row].tolist()}
        if row % 2:
            record["heading_rad"] = a["trajectory.heading_rad"][row].tolist()
        records.append(record)
        expected[(scene_id, record["candidate_id"])] = int(a["label"][row])
    return root, records, expected


def _write_jsonl(path, records, extra_lines=()):
    lines = [json.dumps(r) for r in records] + list(extra_lines)
    path.write_text("\n".join(lines) + "\n")


def _bad_lines(good):
    nan = dict(good, candidate_id="nan", x_m=[math.nan] + good["x_m"][1:])
    backwards = dict(good, candidate_id="back", t_s=good["t_s"][::-1])
    unknown = dict(good, candidate_id="lost", scene_id="no-such-scene")
    far = dict(good, candidate_id="far", t_s=[0.0] + good["t_s"], x_m=[500.0] + [v + 500 for v in good["x_m"]],
               y_m=[0.0] + good["y_m"])
    missing = {k: v for k, v in good.items() if k != "y_m"}
    return [json.dumps(nan), json.dumps(backwards), json.dumps(unknown), json.dumps(far),
            json.dumps(missing), "{not json"]


def test_score_jsonl_with_bad_records(planner_run, capsys):
    root, records, expected = planner_run
    path = root / "plans.jsonl"
    _write_jsonl(path, records, _bad_lines(records[0]))
    out = root / "scores.jsonl"
    assert main(["score", "--scenes", str(root / "scenes"), "--trajectories", str(path), "--out", str(out),
                 "--no-progress"]) == 0
    scored = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(scored) == len(records)
    agree = np.mean([r["label"] == ["no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration",
                                    "illegal_lane_change"][expected[(r["scene_id"], r["candidate_id"])]]
                     for r in scored])
    assert agree >= 0.9
    for record in scored:
        assert set(record["labels"]) == {"no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration",
                                         "illegal_lane_change"}
        assert len(record["reasons"]) == sum(v for k, v in record["labels"].items() if k != "no_risk") + \
            (1 if record["labels"]["illegal_lane_change"] and record["rules"]["line"]["crossed"]
             and record["rules"]["drivable"]["departed"] else 0)
        assert record["horizon_complete"] and record["scored_horizon_s"] == pytest.approx(3.0)
    errors = (root / "scores.jsonl.errors.txt").read_text().splitlines()
    first_bad = len(records) + 1
    expected_errors = [f"{path}:{first_bad}: field 'x_m' is not finite at index 0",
                       f"{path}:{first_bad + 1}: field 't_s' does not increase",
                       f"{path}:{first_bad + 2}: unknown scene id 'no-such-scene'",
                       f"{path}:{first_bad + 3}: starts 500.00 m from the ego's rear axle at t0",
                       f"{path}:{first_bad + 4}: missing field(s) ['y_m']",
                       f"{path}:{first_bad + 5}: not JSON"]
    for want in expected_errors:
        assert any(line.startswith(want) for line in errors), (want, errors)
    assert len(errors) == len(expected_errors)
    printed = capsys.readouterr().out
    assert "6 bad record(s)" in printed and "scored" in printed


def test_parquet_wide_and_long_score_like_jsonl(planner_run):
    import pyarrow as pa
    import pyarrow.parquet as pq

    root, records, _ = planner_run
    plain = [{k: v for k, v in r.items() if k != "heading_rad"} for r in records]
    _write_jsonl(root / "plain.jsonl", plain)
    pq.write_table(pa.Table.from_pylist(plain), root / "wide.parquet")
    long_rows = [{"scene_id": r["scene_id"], "candidate_id": r["candidate_id"], "t_s": t, "x_m": x, "y_m": y}
                 for r in plain for t, x, y in zip(r["t_s"], r["x_m"], r["y_m"])]
    pq.write_table(pa.Table.from_pylist(long_rows), root / "long.parquet")
    outputs = {}
    for name in ("plain.jsonl", "wide.parquet", "long.parquet"):
        out = root / f"{name}.scores.parquet"
        assert main(["score", "--scenes", str(root / "scenes"), "--trajectories", str(root / name), "--out", str(out),
                     "--format", "parquet", "--no-progress"]) == 0
        table = pq.read_table(out).to_pydict()
        outputs[name] = dict(zip(zip(table["scene_id"], table["candidate_id"]), table["label"]))
        assert json.loads(table["record_json"][0])["label"] == table["label"][0]
    assert outputs["plain.jsonl"] == outputs["wide.parquet"] == outputs["long.parquet"]
    assert len(outputs["plain.jsonl"]) == len(records)


def test_global_frame_needs_a_global_pose(planner_run):
    root, records, _ = planner_run
    _write_jsonl(root / "global.jsonl", records[:2])
    out = root / "global.scores.jsonl"
    assert main(["score", "--scenes", str(root / "scenes"), "--trajectories", str(root / "global.jsonl"),
                 "--out", str(out), "--frame", "global", "--no-progress"]) == 1
    errors = (root / "global.scores.jsonl.errors.txt").read_text()
    assert errors.count("has no global pose") == 2


def test_global_to_ego_frame_inverts_the_pose():
    """A path built in the ego frame, placed in a global frame by hand (rotate, then translate), comes back."""
    t = np.arange(1, 31) * 0.1
    x, y, heading = 8.0 * t, 0.3 * np.sin(t), 0.1 * t
    pose = {"x_m": 1234.5, "y_m": -678.9, "heading_rad": 2.5}
    c, s = math.cos(pose["heading_rad"]), math.sin(pose["heading_rad"])
    world = Candidate(scene_id="s", candidate_id="c", t_s=t, x_m=pose["x_m"] + c * x - s * y,
                      y_m=pose["y_m"] + s * x + c * y, heading_rad=heading + pose["heading_rad"] + 2 * np.pi,
                      speed_mps=None, where="here")
    back = to_ego_frame(world, pose)
    np.testing.assert_allclose(back.x_m, x, atol=1e-9)
    np.testing.assert_allclose(back.y_m, y, atol=1e-9)
    np.testing.assert_allclose(np.unwrap(back.heading_rad) - 2 * np.pi * np.round(back.heading_rad[0] / (2 * np.pi)),
                               heading, atol=1e-9)


def test_an_unwritable_output_is_one_line_before_any_work(planner_run, tmp_path, capsys):
    root, records, _ = planner_run
    _write_jsonl(tmp_path / "plans.jsonl", records[:1])
    (tmp_path / "a-file").write_text("")
    assert main(["score", "--scenes", str(root / "scenes"), "--trajectories", str(tmp_path / "plans.jsonl"),
                 "--out", str(tmp_path / "a-file" / "scores.jsonl"), "--no-progress"]) == 2
    assert "output folder" in capsys.readouterr().err


def test_reader_refuses_duplicates_and_unknown_fields(tmp_path):
    good = {"scene_id": "a", "candidate_id": 1, "t_s": [0.1, 0.2], "x_m": [1, 2], "y_m": [0, 0]}
    path = tmp_path / "c.jsonl"
    _write_jsonl(path, [good, good, dict(good, candidate_id=2, yaw=[0, 0]), dict(good, candidate_id=3, x_m=[1])])
    candidates, errors = read_candidates(path)
    assert [c.candidate_id for c in candidates] == ["1"]
    assert errors[0].startswith(f"{path}:2: candidate 1 of scene a repeats {path}:1")
    assert errors[1].startswith(f"{path}:3: unknown field(s) ['yaw']")
    assert errors[2].startswith(f"{path}:4: field 'x_m' has 1 values; t_s has 2")


def test_a_corpus_of_bad_candidate_records_each_gets_its_own_line(planner_run, tmp_path, capsys):
    """Every wrong record seen when the command was attacked: one error line each, naming the field; the good
    record beside them is still scored."""
    root, records, _ = planner_run
    good = records[0]
    n = len(good["t_s"])
    bad = {
        "time 1e300": dict(good, candidate_id="t", t_s=[0.0] + [1e300] * (n - 1)),
        "pose at 1e300": dict(good, candidate_id="x", x_m=good["x_m"][:-1] + [1e300]),
        "pose 50 km away": dict(good, candidate_id="far", x_m=good["x_m"][:-1] + [50_000.0]),
        "strings as numbers": dict(good, candidate_id="s", x_m=[str(v) for v in good["x_m"]]),
        "booleans as numbers": dict(good, candidate_id="b", y_m=[True] + good["y_m"][1:]),
    }
    path = tmp_path / "plans.jsonl"
    lines = [json.dumps(good)] + [json.dumps(r) for r in bad.values()]
    path.write_bytes(("\n".join(lines) + "\n").encode() + b'{"scene_id": "caf\xe9"}\n')   # a non-UTF-8 line
    out = tmp_path / "scores.jsonl"
    assert main(["score", "--scenes", str(root / "scenes"), "--trajectories", str(path), "--out", str(out),
                 "--no-progress"]) == 0
    errors = (tmp_path / "scores.jsonl.errors.txt").read_text().splitlines()
    assert len(errors) == len(bad) + 1, errors
    for number, message in [(2, "'t_s' is 1e+300"), (3, "'x_m' is 1e+300"), (4, "a pose 50000 m from the ego"),
                            (5, "holds '"), (6, "holds True"), (7, "not UTF-8")]:
        assert any(e.startswith(f"{path}:{number}:") and message in e for e in errors), (number, errors)
    assert [json.loads(line)["candidate_id"] for line in out.read_text().splitlines()] == [good["candidate_id"]]


def test_nothing_to_score_and_an_out_folder_are_one_line_errors(planner_run, tmp_path, capsys):
    root, records, _ = planner_run
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    plans = tmp_path / "plans.jsonl"
    _write_jsonl(plans, records[:1])
    procedural_scenes_have_no_logged_future = ["--logged"]
    for argv, message in [(["--trajectories", str(empty), "--out", str(tmp_path / "a.jsonl")], "holds no candidate"),
                          ([*procedural_scenes_have_no_logged_future, "--out", str(tmp_path / "b.jsonl")],
                           "no scene has a logged future"),
                          (["--trajectories", str(plans), "--out", str(tmp_path)], "is a folder")]:
        assert main(["score", "--scenes", str(root / "scenes"), *argv, "--no-progress"]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (argv, err)


def test_chunked_stream_writes_what_one_chunk_writes(planner_run, monkeypatch):
    """The job streams a chunk at a time with a bounded scene cache: chunks of 5 candidates, 2 scenes held and
    2 error lines kept give the same records in the same (input) order, every error in the file, and the
    Parquet output one row group per chunk with the same rows."""
    import pyarrow.parquet as pq

    from drivemrp.render import score_job

    root, records, _ = planner_run
    # Interleaved scenes and bad records, so chunks cut scenes apart and scenes leave the cache and come back.
    mixed = [records[k] for k in np.argsort([i % 4 * 100 + i for i in range(len(records))])[::-1]]
    path = root / "mixed.jsonl"
    _write_jsonl(path, mixed, _bad_lines(records[0]))
    whole = score_job.score_candidates(root / "scenes", path, root / "whole.jsonl", progress=False)
    monkeypatch.setattr(score_job, "CANDIDATES_PER_CHUNK", 5)
    monkeypatch.setattr(score_job, "SCENES_HELD", 2)
    monkeypatch.setattr(score_job, "ERRORS_SHOWN", 2)
    chunked = score_job.score_candidates(root / "scenes", path, root / "chunked.jsonl", progress=False)
    assert (root / "whole.jsonl").read_text() == (root / "chunked.jsonl").read_text()
    order = [(r["scene_id"], r["candidate_id"]) for r in map(json.loads, (root / "chunked.jsonl").open())]
    assert order == [(r["scene_id"], r["candidate_id"]) for r in mixed]
    assert chunked.num_scored == whole.num_scored == len(mixed)
    assert chunked.num_errors == whole.num_errors == 6 and len(chunked.errors) == 2
    assert (root / "chunked.jsonl.errors.txt").read_text() == (root / "whole.jsonl.errors.txt").read_text()
    assert chunked.counts == whole.counts
    score_job.score_candidates(root / "scenes", path, root / "chunked.parquet", out_format="parquet", progress=False)
    table = pq.ParquetFile(root / "chunked.parquet")
    assert table.num_row_groups > 1
    assert table.read().column("record_json").to_pylist() == [
        json.dumps(json.loads(line), sort_keys=True) for line in (root / "whole.jsonl").read_text().splitlines()]


def test_a_failed_job_leaves_no_partial_output(planner_run, monkeypatch):
    """Records are written as they are scored, into a temporary file: a job that fails midway leaves neither
    the records file nor the errors file (a partial records file would read as a whole one)."""
    from drivemrp.render import score_job

    root, records, _ = planner_run
    path = root / "fail.jsonl"
    _write_jsonl(path, records)
    monkeypatch.setattr(score_job, "CANDIDATES_PER_CHUNK", 4)
    calls = []
    real = score_job._scored_record

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) > 6:
            raise RuntimeError("disk gone")
        return real(*args, **kwargs)

    monkeypatch.setattr(score_job, "_scored_record", failing)
    with pytest.raises(RuntimeError):
        score_job.score_candidates(root / "scenes", path, root / "fail-out.jsonl", progress=False)
    assert not (root / "fail-out.jsonl").exists() and not (root / "fail-out.jsonl.errors.txt").exists()
    assert not list(root.glob(".fail-out.jsonl*"))
