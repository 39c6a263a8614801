"""The README's VLM and metric commands through the CLI, as a user types them: vlm tiny, train, predict (cut
short, then resumed), vlm merge, the baselines and eval. Exit codes, and what each leaves on disk."""

import json

import pytest

from drivemrp.cli import main
from tests.conftest import REPO_ROOT


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.slow
def test_the_readme_vlm_chain_runs_through_the_cli(dataset_dir, tmp_path, capsys):
    model, train_dir = tmp_path / "tiny-qwen2_5_vl", tmp_path / "train-tiny"
    assert main(["vlm", "tiny", "--arch", "qwen2_5_vl", "--data", str(dataset_dir), "--out", str(model)]) == 0
    assert (model / "config.json").is_file()
    assert main(["train", "--config", str(REPO_ROOT / "configs" / "train" / "tiny_cpu.yaml"),
                 "--set", f"model={model}", "--set", f"data={dataset_dir}", "--set", f"output_dir={train_dir}",
                 "--set", "optim.max_steps=4", "--set", "eval_steps=4", "--set", "save_steps=4",
                 "--set", "max_eval_samples=2", "--set", "report_to=none", "--set", "mode=lora"]) == 0
    adapter = train_dir / "adapter"
    assert (adapter / "adapter_config.json").is_file()

    predict = ["predict", "--model", str(model), "--adapter", str(adapter), "--data", str(dataset_dir),
               "--split", "train", "--max-new-tokens", "24", "--no-progress"]
    whole = tmp_path / "whole.jsonl"
    assert main([*predict, "--out", str(whole)]) == 0
    expected = _records(whole)
    assert len(expected) >= 6          # the train split: the tiny dataset's test split holds 2
    # Cut short after 3, then resumed: the first 3 are kept as they are, the rest appended, each id once.
    resumed = tmp_path / "resumed.jsonl"
    assert main([*predict, "--out", str(resumed), "--max-samples", "3"]) == 0
    first_three = resumed.read_text()
    assert len(_records(resumed)) == 3
    assert main([*predict, "--out", str(resumed)]) == 0
    assert resumed.read_text().startswith(first_three)
    assert [(r["id"], r["text"]) for r in _records(resumed)] == [(r["id"], r["text"]) for r in expected]

    merged = tmp_path / "merged"
    assert main(["vlm", "merge", "--model", str(model), "--adapter", str(adapter), "--out", str(merged)]) == 0
    merged_predictions = tmp_path / "merged.jsonl"
    assert main(["predict", "--model", str(merged), "--data", str(dataset_dir), "--split", "train",
                 "--max-new-tokens", "24", "--no-progress", "--out", str(merged_predictions)]) == 0
    assert [r["text"] for r in _records(merged_predictions)] == [r["text"] for r in expected]

    preds = []
    for name, extra in (("rules", []), ("majority", []), ("random", ["--seed", "0"])):
        out = tmp_path / f"{name}.jsonl"
        assert main(["baseline", name, "--data", str(dataset_dir), "--split", "train", "--out", str(out), *extra]) == 0
        assert len(_records(out)) == len(expected)
        preds += ["--pred", str(out)]
    report = tmp_path / "report"
    capsys.readouterr()
    assert main(["eval", "--pred", str(whole), *preds, "--data", str(dataset_dir), "--split", "train",
                 "--out", str(report), "--no-bertscore"]) == 0
    assert "report.md" in capsys.readouterr().out
    table = (report / "report.md").read_text()
    assert all(name in table for name in ("whole", "rules", "majority", "random"))
