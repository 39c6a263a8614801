"""predict: a torn tail is repaired before appending, another model/adapter is refused, bad arguments and
unwritable outputs are one-line errors (the CLI returns 2, no traceback)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from drivemrp.errors import DriveMRPError


def _predict(model, data, out, **kwargs):
    from drivemrp.vlm.predict import predict_split

    return predict_split(str(model), str(data), "test", out, batch_size=4, max_new_tokens=6, progress=False,
                         **kwargs)


def test_a_torn_last_line_is_cut_before_the_resume_appends(tiny_models, dataset_dir, tmp_path):
    out = tmp_path / "preds.jsonl"
    first = _predict(tiny_models["qwen2_5_vl"], dataset_dir, out)
    lines = out.read_bytes().splitlines(keepends=True)
    out.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # killed mid-write
    again = _predict(tiny_models["qwen2_5_vl"], dataset_dir, out)
    assert again["predicted"] == 1
    records = [json.loads(line) for line in out.read_text().splitlines()]   # every line whole JSON
    assert sorted(r["id"] for r in records) == sorted({r["id"] for r in records})
    assert len(records) == first["total"]


def test_another_model_or_setting_is_refused_naming_it(tiny_models, dataset_dir, tmp_path):
    out = tmp_path / "preds.jsonl"
    _predict(tiny_models["qwen2_5_vl"], dataset_dir, out)
    with pytest.raises(DriveMRPError, match="differs in: .*model"):
        _predict(tiny_models["llava"], dataset_dir, out)
    copy = tmp_path / "same-path-other-weights"
    shutil.copytree(tiny_models["qwen2_5_vl"], copy)
    other = tmp_path / "other.jsonl"
    _predict(copy, dataset_dir, other)
    config = json.loads((copy / "config.json").read_text())
    config["initializer_range"] = 0.5
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(DriveMRPError, match=r"differs in: model_identity.files.config.json"):
        _predict(copy, dataset_dir, other)
    with pytest.raises(DriveMRPError, match="max_new_tokens"):
        from drivemrp.vlm.predict import predict_split

        predict_split(str(tiny_models["qwen2_5_vl"]), str(dataset_dir), "test", out, max_new_tokens=7,
                      progress=False)


def test_cut_repeats_cuts_each_answer_as_the_sentence_rule_says(tiny_models, dataset_dir, tmp_path, monkeypatch):
    from drivemrp.sentences import cut_at_repeated_sentence
    from drivemrp.vlm import predict

    # The random model's own answers, every second one ending in a loop as a half-trained model writes them.
    generated = predict.generate_texts
    monkeypatch.setattr(predict, "generate_texts", lambda *a, **k: [
        text + ("\nThe risk is collision. The risk is collision." if k % 2 else "")
        for k, text in enumerate(generated(*a, **k))])
    plain, cut = tmp_path / "plain.jsonl", tmp_path / "cut.jsonl"
    _predict(tiny_models["qwen2_5_vl"], dataset_dir, plain, label_completion=False)
    summary = _predict(tiny_models["qwen2_5_vl"], dataset_dir, cut, label_completion=False, cut_repeats=True)
    plain_rows = {r["id"]: r for r in map(json.loads, plain.read_text().splitlines())}
    cut_rows = [json.loads(line) for line in cut.read_text().splitlines()]
    assert len(cut_rows) == len(plain_rows) and summary["cut_at_repeat"] == sum(r["cut_at_repeat"] for r in cut_rows)
    for row in cut_rows:   # greedy decoding: the same answers, each cut by the rule
        assert (row["text"], row["cut_at_repeat"]) == cut_at_repeated_sentence(plain_rows[row["id"]]["text"])
        assert plain_rows[row["id"]]["cut_at_repeat"] is False
    assert summary["cut_at_repeat"] >= len(cut_rows) // 4
    with pytest.raises(DriveMRPError, match="differs in: .*cut_repeats"):
        _predict(tiny_models["qwen2_5_vl"], dataset_dir, cut, label_completion=False)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "drivemrp.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("flag, value", [("--batch-size", 0), ("--max-new-tokens", -1)])
def test_bad_predict_arguments_are_one_line(tiny_models, dataset_dir, tmp_path, flag, value):
    result = _cli("predict", "--model", tiny_models["qwen2_5_vl"], "--data", dataset_dir, "--out",
                  tmp_path / "p.jsonl", flag, value)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{flag} {value}: expected an integer >= 1" in result.stderr


def test_unwritable_outputs_are_one_line_errors(tiny_models, dataset_dir, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    runs = [("vlm", "tiny", "--arch", "llava", "--out", blocker / "model"),
            ("predict", "--model", tiny_models["qwen2_5_vl"], "--data", dataset_dir, "--out", blocker / "p.jsonl"),
            ("train", "--set", f"model={tiny_models['qwen2_5_vl']}", "--set", f"data={dataset_dir}",
             "--set", f"output_dir={blocker / 'run'}")]
    for args in runs:
        result = _cli(*args)
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert "not writable" in result.stderr


def test_vlm_tiny_with_a_missing_dataset_fails(tmp_path):
    result = _cli("vlm", "tiny", "--arch", "llava", "--out", tmp_path / "m", "--data", tmp_path / "missing")
    assert result.returncode == 2 and "no split files" in result.stderr and not (tmp_path / "m").exists()


def test_train_leaves_no_empty_folder_after_an_early_error(tiny_models, tmp_path):
    result = _cli("train", "--set", f"model={tiny_models['qwen2_5_vl']}", "--set", f"data={tmp_path / 'missing'}",
                  "--set", f"output_dir={tmp_path / 'run'}")
    assert result.returncode == 2 and "dataset folder not found" in result.stderr
    assert not (tmp_path / "run").exists()


def test_scored_candidates_rendered_by_score_load_in_predict(tiny_models, tmp_path):
    """The DriveMRP-Agent use: a planner's candidates scored and rendered (`score --render`), then judged by a
    VLM (`predict`) like any test split."""
    from drivemrp.cli import main
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
    from drivemrp.sim.sources.procedural.generation_job import generate_scene_files
    from drivemrp.sim.scene.files import read_scene_shard

    generate_scene_files(ProceduralSceneConfig(), num_scenes=2, seed=9, out_dir=tmp_path / "scenes", workers=1,
                         progress=False)
    metas = read_scene_shard(next((tmp_path / "scenes").glob("*.npz"))).metas
    t = [round(0.1 * k, 1) for k in range(1, 31)]
    plans = [{"scene_id": m.scene_id, "candidate_id": f"p{k}", "t_s": t, "x_m": [v * (4 + 2 * k) for v in t],
              "y_m": [0.0] * 30} for m in metas for k in range(2)]
    (tmp_path / "plans.jsonl").write_text("".join(json.dumps(p) + "\n" for p in plans))
    assert main(["score", "--scenes", str(tmp_path / "scenes"), "--trajectories", str(tmp_path / "plans.jsonl"),
                 "--out", str(tmp_path / "scores.jsonl"), "--render", str(tmp_path / "judge"), "--no-progress"]) == 0
    scored = [json.loads(line) for line in (tmp_path / "scores.jsonl").read_text().splitlines()]
    result = _predict(tiny_models["qwen2_5_vl"], tmp_path / "judge", tmp_path / "preds.jsonl")
    assert result["total"] == len(scored) == 4
    rendered = [json.loads(line) for line in (tmp_path / "judge" / "test.jsonl").read_text().splitlines()]
    assert len(rendered) == 4


@pytest.mark.slow   # multi-process; in the slow job (scripts/test.sh --slow) to keep the suite near 10 min
def test_two_process_accelerate_predict_covers_each_id_once_and_equals_one_process(tiny_models, dataset_dir,
                                                                                    tmp_path):
    """accelerate launch with 2 CPU processes: each predicts every other sample into its shard; the merged file
    holds each id exactly once, in split order, with the texts one process gives."""
    import json
    import os
    import subprocess
    import sys

    from drivemrp.vlm.predict import predict_split
    from tests.conftest import REPO_ROOT

    model = str(tiny_models["qwen2_5_vl"])
    args = ["--model", model, "--data", str(dataset_dir), "--split", "train", "--max-samples", "9",
            "--batch-size", "1", "--max-new-tokens", "6", "--no-progress"]   # 9: the processes get 5 and 4
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO_ROOT)}
    launch = [sys.executable, "-m", "accelerate.commands.launch", "--config_file",
              str(REPO_ROOT / "configs" / "accelerate" / "cpu_ddp_2proc.yaml"), "--main_process_port", "29533",
              "-m", "drivemrp.vlm.predict", *args, "--out", str(tmp_path / "two.jsonl")]
    result = subprocess.run(launch, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "process 0 of 2" in result.stdout and "process 1 of 2" in result.stdout
    assert not list(tmp_path.glob("two.jsonl.shard-*"))                     # merged and removed
    two = [json.loads(line) for line in (tmp_path / "two.jsonl").read_text().splitlines()]
    split_ids = [json.loads(line)["id"] for line in (dataset_dir / "train.jsonl").read_text().splitlines()][:9]
    assert [r["id"] for r in two] == split_ids                               # each id once, split order
    predict_split(model, str(dataset_dir), "train", tmp_path / "one.jsonl", batch_size=1, max_new_tokens=6,
                  max_samples=9, progress=False)
    one = [json.loads(line) for line in (tmp_path / "one.jsonl").read_text().splitlines()]
    assert [(r["id"], r["text"]) for r in two] == [(r["id"], r["text"]) for r in one]
