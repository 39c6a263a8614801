"""``bench learnability`` end to end on the session's tiny dataset: a few seconds of training, every figure of
its JSON recomputed from the files it left (scikit-learn for the label metrics), the plot a real PNG."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.metrics import accuracy_score, f1_score

from drivemrp.eval.dataset_split import read_split
from drivemrp.label_parser import parse_risk_label
from drivemrp.risk_labels import LABELS_IN_ORDER
from tests.image_checks import assert_drawn_png


def _macro_f1(truth, predicted):
    # The DriveMRP metric's macro average: over the five labels, an unparseable answer wrong.
    return f1_score(truth, [p if p is not None else "unparsed" for p in predicted], labels=list(LABELS_IN_ORDER),
                    average="macro", zero_division=0)


@pytest.mark.slow
def test_learnability_bench_figures_match_its_files(dataset_dir, tmp_path, capsys):
    from drivemrp.cli import main

    out = tmp_path / "bench"
    code = main(["bench", "learnability", "--data", str(dataset_dir), "--out", str(out), "--steps", "6",
                 "--curve-points", "2", "--max-test-samples", "6", "--no-bertscore", "--json",
                 "--set", "optim.batch_size=2", "--set", "mode=full", "--set", "optim.learning_rate=0.001"])
    assert code == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("accuracy", "macro_f1", "majority_accuracy", "train_minutes", "tokens_per_image"):
        assert key in result
    assert result == json.loads((out / "learnability.json").read_text())
    assert result["global_step"] == result["budget_steps"] == 6 and result["train_minutes"] > 0
    assert result["tokens_per_image"] == {"bev.png": 32, "front_view.png": 32}   # tiny_cpu.yaml: 112 x 224 px
    assert result["vision_label_loss_weight"] == 1.0   # tiny_cpu.yaml: the label loss on the image features
    assert result["decoder_label_loss_weight"] == 1.0  # and on the decoder's answer states
    records = [json.loads(line) for line in (out / "preds" / "tiny_qwen2_5_vl.jsonl").read_text().splitlines()]
    truth_by_id = {s.sample_id: s.label for s in read_split(dataset_dir, "test")}
    assert len(records) == result["test_samples"] == min(6, len(truth_by_id))
    truth = [truth_by_id[r["id"]] for r in records]
    predicted = [parse_risk_label(r["text"]) for r in records]
    assert result["accuracy"] == pytest.approx(accuracy_score(truth, [p or "unparsed" for p in predicted]))
    assert result["macro_f1"] == pytest.approx(_macro_f1(truth, predicted))
    assert result["parseable_share"] == pytest.approx(np.mean([p is not None for p in predicted]))
    train_labels = [s.label for s in read_split(dataset_dir, "train")]
    best = max(train_labels.count(label) for label in train_labels)
    majority = next(label for label in train_labels if train_labels.count(label) == best)   # ties: first seen
    assert result["majority_accuracy"] == pytest.approx(accuracy_score(truth, [majority] * len(truth)))
    assert [p["step"] for p in result["learning_curve"]] == [3, 6]   # two even shares of the six steps
    after = [p["accuracy_after_reference_analysis"] for p in result["learning_curve"]]
    assert all(0.0 <= a <= 1.0 for a in after) and result["accuracy_after_reference_analysis"] == after[-1]
    # The session dataset's captions are in the verdicts style (synth's default): every fact scored on the
    # predicted samples; the contact fact's risky share read straight off the reference captions.
    agreement = result["verdict_agreement"]
    assert set(agreement) == {"braking", "acceleration", "lateral", "contact"}
    assert all(fact["samples"] == result["test_samples"] for fact in agreement.values())
    captions = {s.sample_id: s.caption for s in read_split(dataset_dir, "test")}
    hits = [" runs into " in captions[r["id"]].split("#Trajectory risk:")[0] for r in records]
    assert agreement["contact"]["risky_share"] == pytest.approx(np.mean(hits))
    assert result["dims"] == "tiny_wide" and result["parameters"]["total"] > 500_000   # the bench's default widths
    assert_drawn_png(out / "learning_curve.png")
    assert (out / "report" / "report.md").is_file()
    scored = json.loads((out / "report" / "report.json").read_text())["methods"]["tiny_qwen2_5_vl"]
    assert result["fact_precision"] == scored["fact_precision"] and result["fact_recall"] == scored["fact_recall"]
    assert 0.0 <= result["fact_recall"] <= 1.0   # (precision is None where six steps' answers made no claim)
    assert result["fact_precision"] is None or 0.0 <= result["fact_precision"] <= 1.0


def test_the_linear_schedule_scales_the_trainers_rate_by_the_budget_left(monkeypatch):
    import torch
    from transformers import get_constant_schedule

    import types

    from drivemrp.experiments import learnability_bench
    from drivemrp.experiments.learnability_bench import _budget_callback

    now = 1000.0       # a stopped clock: the factors read the share of the budget from it
    monkeypatch.setattr(learnability_bench, "time", types.SimpleNamespace(perf_counter=lambda: now))
    weights = torch.nn.Parameter(torch.zeros(3))
    optimiser = torch.optim.AdamW([weights], lr=0.01)
    scheduler = get_constant_schedule(optimiser)
    budget = _budget_callback(2.0, None, 1, measure=None, schedule="linear")
    budget.on_train_begin(None, None, None, lr_scheduler=scheduler)
    for left in (1.0, 0.75, 0.25, 0.0):
        budget.start = now - 120.0 * (1.0 - left)   # as if that share had run
        optimiser.step()
        scheduler.step()
        assert scheduler.get_last_lr()[0] == pytest.approx(0.01 * left, abs=1e-5)
        assert optimiser.param_groups[0]["lr"] == pytest.approx(0.01 * left, abs=1e-5)
    constant = get_constant_schedule(torch.optim.AdamW([weights], lr=0.01))
    _budget_callback(2.0, None, 1, measure=None, schedule="constant").on_train_begin(None, None, None,
                                                                                   lr_scheduler=constant)
    constant.optimizer.step()
    constant.step()
    assert constant.get_last_lr()[0] == pytest.approx(0.01)


@pytest.mark.parametrize("elapsed, expected", [(0.0, 1.0), (60.0, 1.0), (96.0, 1.0), (108.0, 0.5), (120.0, 0.0),
                                               (150.0, 0.0)])
def test_hold_decay_keeps_the_rate_until_the_last_fifth_of_the_budget(elapsed, expected, monkeypatch):
    import types

    from drivemrp.experiments import learnability_bench
    from drivemrp.experiments.learnability_bench import _budget_callback

    # A stopped clock: on a busy machine the real one runs on between setting the start and reading the factor.
    now = 1000.0
    monkeypatch.setattr(learnability_bench, "time", types.SimpleNamespace(perf_counter=lambda: now))
    budget = _budget_callback(2.0, None, 1, measure=None, schedule="hold_decay")
    budget.start, budget.paused_s = now - elapsed, 0.0
    assert budget.lr_factor(step=0) == pytest.approx(expected, abs=1e-4)
    # a step budget: the same shares read from the step count, never the clock
    steps = _budget_callback(None, 120, 1, measure=None, schedule="hold_decay")
    steps.start, steps.paused_s = now - 1e6, 0.0
    assert steps.lr_factor(step=int(elapsed)) == pytest.approx(expected, abs=1e-4)


def test_the_reference_prefix_ends_at_the_risk_header(dataset_dir):
    from drivemrp.vlm.inputs import InputConfig, read_split_rows
    from drivemrp.experiments.learnability_bench import reference_analysis_prefix

    rows = read_split_rows(dataset_dir, "test", InputConfig())
    assert rows
    for row in rows:
        answer = row["messages"][-1]["content"][0]["text"]
        prefix = reference_analysis_prefix(answer)
        assert answer.startswith(prefix) and prefix.endswith("#Trajectory risk:")
        assert "#Trajectory analysis:" in prefix and parse_risk_label(prefix) is None   # the label is left out
        # the bench reads a continuation after the header as this; the reference's own tail reads as its label
        assert parse_risk_label(f"#Trajectory risk: {answer[len(prefix):].strip()}") == row["label"]
    assert reference_analysis_prefix("#Scene description: a road. Risk: no risk.") is None


def test_a_continued_answer_starts_where_the_model_itself_would_go_on(tiny_models, dataset_dir):
    """generate_texts with a prefix: its first new token is the argmax of the model's own next-token logits
    after prompt + prefix (one plain forward pass, no generate)."""
    import torch
    from PIL import Image

    from drivemrp.vlm.inputs import InputConfig, read_split_rows
    from drivemrp.vlm.predict import generate_texts
    from drivemrp.vlm.processors import load_model, load_processor

    model_dir = str(tiny_models["qwen2_5_vl"])
    model, _ = load_model(model_dir)
    model.eval()
    processor = load_processor(model_dir)
    row = read_split_rows(dataset_dir, "test", InputConfig())[0]
    prompt_row = {**row, "messages": row["messages"][:-1]}
    prefix = row["messages"][-1]["content"][0]["text"][:60]
    continued = generate_texts(model, processor, [prompt_row], max_new_tokens=1, answer_prefixes=[prefix])[0]
    text = processor.apply_chat_template(prompt_row["messages"], tokenize=False, add_generation_prompt=True) + prefix
    images = [Image.open(p).convert("RGB") for p in row["images"]]
    with torch.inference_mode():
        logits = model(**processor(text=[text], images=[images], return_tensors="pt")).logits[0, -1]
    expected = processor.tokenizer.decode([int(logits.argmax())], skip_special_tokens=True).strip()
    assert continued == expected
    with pytest.raises(ValueError):   # one prefix per row, never silently paired with the wrong one
        generate_texts(model, processor, [prompt_row, prompt_row], max_new_tokens=1, answer_prefixes=[prefix])


def test_a_reused_model_folder_must_have_the_widths_asked_for(tmp_path):
    from drivemrp.errors import DriveMRPError
    from drivemrp.experiments.learnability_bench import _check_reused_widths

    (tmp_path / "config.json").write_text(json.dumps({"text_config": {"hidden_size": 64}}))
    _check_reused_widths(tmp_path, "tiny")
    with pytest.raises(DriveMRPError, match="hidden_size 64, expected 128 for --dims tiny_wide"):
        _check_reused_widths(tmp_path, "tiny_wide")
