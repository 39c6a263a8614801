"""The paper's experiments as commands: the ablation runner (every variant trained, predicted and scored,
resumable, the table in the paper's layout with the quoted row marked) and the comparison of prediction
files (rows by model, zero-shot first, scored as ``drivemrp eval`` scores them)."""

from __future__ import annotations

import json
import re

import pytest

from drivemrp.cli import main
from drivemrp.eval.baselines import baseline_predictions, write_predictions
from drivemrp.vlm.inputs import InputConfig, read_split_rows


def test_the_no_projection_variant_feeds_the_plain_front_view_and_says_so(dataset_dir):
    drawn = read_split_rows(dataset_dir, "train", InputConfig())[0]
    plain = read_split_rows(dataset_dir, "train", InputConfig(front_view_projection=False))[0]
    assert drawn["images"][0] == plain["images"][0] and drawn["images"][0].endswith("/bev.png")
    assert drawn["images"][1].endswith("/front_view.png") and plain["images"][1].endswith("/front_view_plain.png")
    prompt = plain["messages"][0]["content"][-1]["text"]
    assert "drawn in the first" in prompt and "drawn in both" in drawn["messages"][0]["content"][-1]["text"]
    with pytest.raises(ValueError, match="no trajectory"):
        InputConfig(bev=False, front_view_projection=False)


def test_the_prompt_names_the_closest_approach_marks_and_rings_where_the_bev_carries_them(dataset_dir, tmp_path):
    """synth draws them by default: the dataset's JSONL, its LLaMA-Factory export and the training prompt say
    so in the same words; numeric waypoints (a plain BEV) and a dataset without them do not."""
    import shutil

    stored = json.loads((dataset_dir / "train.jsonl").read_text().splitlines()[0])
    drawn = read_split_rows(dataset_dir, "train", InputConfig())[0]
    prompt = drawn["messages"][0]["content"][-1]["text"]
    assert "translucent boxes in the first image" in prompt and "A white ring marks where" in prompt
    assert prompt == stored["messages"][0]["content"][-1]["text"]
    exported = json.loads((dataset_dir / "llamafactory" / "drivemrp_train.json").read_text())[0]
    assert exported["messages"][0]["content"].endswith(prompt)
    waypoints = read_split_rows(dataset_dir, "train", InputConfig(trajectory="waypoints"))[0]
    assert "translucent" not in waypoints["messages"][0]["content"][-1]["text"]
    copy = tmp_path / "without-marks"
    shutil.copytree(dataset_dir, copy)
    metadata = json.loads((copy / "metadata.json").read_text())
    assert metadata["closest_approach_marks"] is True
    (copy / "metadata.json").write_text(json.dumps({**metadata, "closest_approach_marks": False}))
    assert metadata["contact_rings"] is True
    (copy / "metadata.json").write_text(json.dumps({**metadata, "contact_rings": False}))
    ringless = read_split_rows(copy, "train", InputConfig())[0]["messages"][0]["content"][-1]["text"]
    assert ringless == prompt.replace(prompt[prompt.index("A white ring"):prompt.index("Describe")], "")
    (copy / "metadata.json").write_text(json.dumps({**metadata, "closest_approach_marks": False}))
    unmarked = read_split_rows(copy, "train", InputConfig())[0]["messages"][0]["content"][-1]["text"]
    assert unmarked == prompt.replace(prompt[prompt.index("Where the plan"):prompt.index("Describe")], "")


def test_compare_lists_models_zero_shot_first_with_evals_scores_and_the_quoted_rows(dataset_dir, tmp_path, capsys):
    paths = {}
    for kind in ("rules", "majority", "random"):
        paths[kind] = tmp_path / f"{kind}.jsonl"
        write_predictions(baseline_predictions(kind, dataset_dir, "test"), paths[kind])
    out = tmp_path / "compare"
    code = main(["experiment", "compare", "--data", str(dataset_dir), "--no-bertscore", "--out", str(out),
                 "--pred", f"B:fine-tuned={paths['rules']}", "--pred", f"A:zero-shot={paths['random']}",
                 "--pred", f"B:zero-shot={paths['majority']}"])
    assert code == 0
    result = json.loads((out / "comparison.json").read_text())
    assert [row["name"] for row in result["rows"]] == ["B, zero-shot", "B, fine-tuned", "A, zero-shot"]
    assert result["rows"][1]["accuracy"] == pytest.approx(100.0)           # the rules baseline is the labels
    code = main(["eval", "--data", str(dataset_dir), "--pred", str(paths["majority"]), "--out", str(tmp_path / "e"),
                 "--no-bertscore"])
    assert code == 0
    direct = json.loads((tmp_path / "e" / "report.json").read_text())["methods"]["majority"]
    assert result["rows"][0]["accuracy"] == pytest.approx(direct["accuracy"])
    assert result["rows"][0]["macro_f1"] == pytest.approx(direct["macro_f1"])
    table = (out / "comparison.md").read_text()
    assert ("| model | ROUGE-1 | ROUGE-2 | ROUGE-L | BERTScore | Fact precision | Fact recall | Accuracy | Recall | F1 |"
            in table)
    assert table.count("quoted from the paper, not measured here") == 2 and "88.03" in table
    capsys.readouterr()
    for argv, message in ((["--pred", "A=nothing.jsonl"], "expected MODEL:SETTING=PATH"),
                          (["--pred", f"A:zero-shot={tmp_path / 'none.jsonl'}"], "not found"),
                          (["--pred", f"A:zero-shot={paths['random']}", "--pred", f"A:zero-shot={paths['rules']}"],
                           "given twice")):
        assert main(["experiment", "compare", "--data", str(dataset_dir), "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err


@pytest.mark.slow
def test_ablation_trains_every_variant_writes_the_table_and_resumes(tiny_models, dataset_dir, tmp_path, capsys):
    out = tmp_path / "ablation"
    argv = ["experiment", "ablation", "--data", str(dataset_dir), "--model", str(tiny_models["qwen2_5_vl"]),
            "--out", str(out), "--max-test-samples", "2", "--no-bertscore", "--no-progress",
            "--set", "optim.max_steps=2", "--set", "eval_split=", "--set", "report_to=none", "--set", "mode=full",
            "--set", "optim.batch_size=2"]
    assert main(argv) == 0
    result = json.loads((out / "ablation.json").read_text())
    assert [row["name"] for row in result["rows"]] == ["BEV + front view (no projection)", "front view + projection",
                                                       "BEV + front view + projection",
                                                       "BEV + front view, waypoints as text"]
    assert all(step == 2 for step in result["steps"].values())
    for variant in result["variants"]:
        lines = (out / variant / "predictions.jsonl").read_text().splitlines()
        assert len(lines) == 2
        summary = json.loads((out / variant / "train" / "train_summary.json").read_text())
        assert summary["config"]["inputs"] == json.loads((out / variant / "done.json").read_text())["fingerprint"][
            "config"]["inputs"]
    # What each variant was fed: the front view only for front_projection, plain images for waypoints.
    inputs = {v: json.loads((out / v / "done.json").read_text())["fingerprint"]["config"]["inputs"]
              for v in result["variants"]}
    assert inputs["front_projection"]["bev"] is False and inputs["waypoints_text"]["trajectory"] == "waypoints"
    assert inputs["bev_front_no_projection"]["front_view_projection"] is False
    table = (out / "ablation.md").read_text()
    assert "| inputs | ROUGE-1 |" in table and "quoted from the paper, not measured here" in table
    # The baselines on the same two samples, and the ordering over every row (variants and baselines).
    assert [row["name"] for row in result["baselines"]] == ["majority baseline", "random baseline"]
    assert "| majority baseline |" in table and "Ordering by accuracy on the same 2 samples: " in table
    ordered = re.split(r" [>=] ", result["ordering"].splitlines()[0].split(": ", 1)[1].rstrip("."))
    assert sorted(part.rsplit(" (", 1)[0] for part in ordered) == sorted(
        row["name"] for row in result["rows"] + result["baselines"])
    assert (out / "ablation.png").stat().st_size > 0 and all(m is not None for m in result["train_minutes"].values())
    capsys.readouterr()
    assert main(argv) == 0                                   # finished variants are not redone
    assert capsys.readouterr().out.count("done before, kept") == 4
