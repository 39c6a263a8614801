"""``bench learnability --method sft+grpo`` end to end on the session's tiny dataset, on a step budget: both arms
scored on the same test samples, the figures those of their own eval reports."""

from __future__ import annotations

import json

import pytest

from tests.image_checks import assert_drawn_png


@pytest.mark.slow
def test_sft_grpo_bench_scores_both_arms_on_the_same_samples(dataset_dir, tmp_path, capsys):
    from drivemrp.cli import main

    out = tmp_path / "bench"
    assert main(["bench", "learnability", "--method", "sft+grpo", "--data", str(dataset_dir), "--out", str(out),
                 "--steps", "8", "--grpo-share", "0.25", "--curve-points", "1", "--max-test-samples", "4",
                 "--no-bertscore", "--json", "--set", "optim.batch_size=2",
                 "--grpo-set", "grpo.num_generations=2", "--grpo-set", "grpo.max_completion_length=16",
                 "--grpo-set", "optim.batch_size=1", "--grpo-set", "logging_steps=1"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result == json.loads((out / "learnability_sft_grpo.json").read_text())
    for arm in ("sft", "sft_grpo"):
        assert {"accuracy", "macro_f1", "fact_precision", "fact_recall", "train_minutes"} <= set(result[arm])
    assert result["sft_grpo"]["sft_steps"] == 6 and result["sft_grpo"]["grpo_steps"] == 2   # 8 steps, a quarter GRPO
    sft = next(iter(json.loads((out / "sft" / "report" / "report.json").read_text())["methods"].values()))
    grpo = next(iter(json.loads((out / "grpo" / "report" / "report.json").read_text())["methods"].values()))
    assert result["sft"]["accuracy"] == pytest.approx(sft["accuracy"] / 100)
    assert result["sft_grpo"]["fact_precision"] == grpo["fact_precision"]
    assert [s["id"] for s in sft["per_sample"]] == [s["id"] for s in grpo["per_sample"]]   # the same test samples
    assert [p["step"] for p in result["grpo_curve"]] == [1, 2]
    assert result["grpo_throughput"]["generations_per_prompt"] == 2
    assert_drawn_png(out / "grpo_curve.png")
