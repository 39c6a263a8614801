"""GRPO against the rules: the rewards worked out by hand for a few answers, the config's refusals, and a 2-step
run through the CLI whose model ``drivemrp predict`` loads."""

import json
from pathlib import Path

import pytest

from drivemrp.config import load_config
from drivemrp.errors import ConfigError
from drivemrp.vlm.grpo_rewards import (completion_text, fact_precision_reward, fact_recall_reward, format_reward,
                                       label_reward, reward_functions)
from drivemrp.vlm.train_config import TrainConfig

RECORD = {
    "id": "s1", "label": "abnormal_deceleration",
    "labels": {"collision": False, "abnormal_deceleration": True, "abnormal_acceleration": False,
               "illegal_lane_change": False, "no_risk": False},
    "features": {"speed_initial_mps": 10.0, "speed_final_mps": 2.0, "final_lateral_offset_m": 0.1},
    "rules": {"collision": {"any_contact": False, "min_distance_m": 4.0, "closest_time_s": 2.0,
                            "first_collision_time_s": None, "contact_class": None,
                            "closest_agent": {"type": "vehicle", "track_id": 3, "visible_at_t0": True},
                            "collision_agent": None},
              "longitudinal": {"peak_decel_mps2": -6.0, "peak_accel_mps2": 0.0, "decel_over_s": 1.0,
                               "accel_over_s": 0.0},
              "line": {"crossed": False, "crossed_line": None, "first_cross_time_s": None},
              "drivable": {"departed": False, "max_departure_m": 0.0, "first_departure_time_s": None}},
    "trajectory": {"t_s": [round(0.1 * k, 1) for k in range(1, 31)]}}

REFERENCE = ("#Scene description: A road.\n#Trajectory analysis: Over the next 3 seconds the planned trajectory slows "
             "down from 10.0 to 2.0 m/s. It brakes harshly, at up to 6.00 m/s². It stays in its lane.\n"
             "#Trajectory risk: It brakes beyond the comfort limit for 1.0 s (peak 6.00 m/s²). Risk: abnormal "
             "deceleration.\n")
# Claims of REFERENCE: horizon, start, end, braking, peak_decel, lane_keeping | decel_over_s, braking, peak_decel:
# 9 claims, all true; its facts (keys): horizon, plan_speed_start, plan_speed_end, braking, peak_decel,
# lane_keeping, decel_over_s = 7.
HALF_WRONG = ("#Scene description: A road.\n#Trajectory analysis: Over the next 3 seconds the planned trajectory "
              "slows down from 10.0 to 5.0 m/s. It brakes harshly, at up to 3.00 m/s². It stays in its lane.\n"
              "#Trajectory risk: It brakes beyond the comfort limit for 1.0 s (peak 3.00 m/s²). Risk: collision.\n")
# 9 claims: end (5.0 vs 2.0) and both peaks (3.00 vs 6.00) false: 6 / 9 true; facts stated: horizon, start,
# braking, lane_keeping, decel_over_s = 5 of 7. Label: collision, not the record's.
REPEATING = "#Trajectory risk: It is risky. Risk: abnormal deceleration. Risk: abnormal deceleration.\n"


def _rewards(answers):
    completions = [[{"role": "assistant", "content": a}] for a in answers]
    columns = dict(label=[RECORD["label"]] * len(answers), reference=[REFERENCE] * len(answers),
                   record=[json.dumps(RECORD)] * len(answers))
    return {"label": label_reward(completions, **columns), "fact_precision": fact_precision_reward(completions, **columns),
            "fact_recall": fact_recall_reward(completions, **columns), "format": format_reward(completions, **columns)}


def test_rewards_of_hand_checked_answers():
    rewards = _rewards([REFERENCE, HALF_WRONG, REPEATING, ""])
    assert rewards["label"] == [1.0, 0.0, 1.0, 0.0]
    assert rewards["fact_precision"] == pytest.approx([1.0, 6 / 9, 0.0, 0.0])   # no claims: nothing right
    assert rewards["fact_recall"] == pytest.approx([1.0, 5 / 7, 0.0, 0.0])
    # the three headers in order: half; no sentence written twice: half
    assert rewards["format"] == [1.0, 1.0, 0.0, 0.5]


def test_completion_text_reads_strings_and_content_parts():
    assert completion_text("a") == "a"
    assert completion_text([{"role": "assistant", "content": [{"type": "text", "text": "a"},
                                                              {"type": "text", "text": "b"}]}]) == "ab"


def test_reward_functions_follow_the_weights():
    functions, weights = reward_functions({"label": 1.0, "fact_precision": 2.0, "fact_recall": 0.0, "format": 0.5})
    assert [f.__name__ for f in functions] == ["label_reward", "fact_precision_reward", "format_reward"]
    assert weights == [1.0, 2.0, 0.5]


@pytest.mark.parametrize("override", ["vision_label_loss_weight=1.0", "risk_loss_weight=2.0",
                                      "risk_only_answer_share=0.5", "sentence_dropout=0.4"])
def test_grpo_refuses_the_sft_only_losses(override):
    with pytest.raises(ConfigError, match="method grpo"):
        load_config(TrainConfig, None, ["method=grpo", "mode=full", override])


def test_grpo_refuses_all_rewards_off():
    zero = [f"grpo.{k}_weight=0" for k in ("label", "fact_precision", "fact_recall", "format")]
    with pytest.raises(ConfigError, match="every reward weight 0"):
        load_config(TrainConfig, None, ["method=grpo", *zero])


def test_a_two_step_grpo_run_through_the_cli_writes_a_model_predict_loads(tiny_models, dataset_dir, tmp_path, capsys):
    from drivemrp.cli import main

    out = tmp_path / "grpo"
    assert main(["train", "--method", "grpo", "--set", f"model={tiny_models['qwen2_5_vl']}",
                 "--set", f"data={dataset_dir}", "--set", f"output_dir={out}", "--set", "optim.max_steps=2",
                 "--set", "optim.batch_size=1", "--set", "grpo.num_generations=2",
                 "--set", "grpo.max_completion_length=12", "--set", "report_to=none", "--set", "logging_steps=1"]) == 0
    assert "trained model:" in capsys.readouterr().out
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["method"] == "grpo" and summary["global_step"] == 2 and summary["adapter"] is None
    assert [p["step"] for p in summary["reward_curve"]] == [1, 2]
    assert {"label", "fact_precision", "fact_recall", "format", "reward"} <= set(summary["reward_curve"][0])
    preds = tmp_path / "preds.jsonl"
    assert main(["predict", "--model", str(out / "model"), "--data", str(dataset_dir), "--split", "test",
                 "--out", str(preds), "--max-samples", "2", "--max-new-tokens", "8"]) == 0
    assert len(preds.read_text().splitlines()) == 2


def test_grpo_from_an_sft_lora_adapter_saves_the_merge_as_a_whole_model(tiny_models, dataset_dir, tmp_path):
    """A LoRA SFT run, then GRPO with ``grpo.sft_adapter``: the SFT adapter is merged into the base before GRPO's
    own LoRA, and the result (which fits only that merge) is saved merged, as a whole model predict loads alone."""
    import torch
    from safetensors.torch import load_file

    from drivemrp.cli import main
    from drivemrp.vlm.train import train
    from tests.vlm.conftest import tiny_train_config

    base = tiny_models["qwen2_5_vl"]
    sft = train(tiny_train_config(base, dataset_dir, tmp_path / "sft", "optim.max_steps=2", "save_steps=2"))
    assert sft["adapter"] is not None
    out = tmp_path / "grpo"
    assert main(["train", "--method", "grpo", "--set", f"model={base}", "--set", f"data={dataset_dir}",
                 "--set", f"output_dir={out}", "--set", "mode=lora", "--set", f"grpo.sft_adapter={sft['adapter']}",
                 "--set", "optim.max_steps=2", "--set", "optim.batch_size=1", "--set", "grpo.num_generations=2",
                 "--set", "grpo.max_completion_length=12", "--set", "report_to=none", "--set", "logging_steps=1"]) == 0
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["adapter"] is None and summary["predict_model"] == str(out / "model")
    assert any("SFT adapter" in note and "merged" in note for note in summary["fallbacks"])
    merged = load_file(str(out / "model" / "model.safetensors"))
    original = load_file(str(Path(base) / "model.safetensors"))
    assert not any(key.endswith(("lora_A.weight", "lora_B.weight")) for key in merged)  # merged, no adapter left
    changed = [key for key in original if key in merged and not torch.equal(original[key], merged[key])]
    # The language model's linears moved (the merged SFT and GRPO LoRAs); the vision tower (no LoRA) did not.
    assert changed and not any("visual" in key for key in changed), changed[:5]
    assert any("visual" in key for key in original)
    # GRPO started from the SFT merge: the saved weights lie nearer base + SFT adapter than the base alone.
    from drivemrp.vlm.predict import attach_adapter
    from drivemrp.vlm.processors import load_model

    sft_model, _ = load_model(base, dtype="fp32")
    sft_merged = attach_adapter(sft_model, sft["adapter"]).merge_and_unload().state_dict()
    to_sft = sum(float((merged[key] - sft_merged[key]).norm()) for key in changed if key in sft_merged)
    to_base = sum(float((merged[key] - original[key]).norm()) for key in changed)
    assert to_sft < 0.5 * to_base, (to_sft, to_base)
    preds = tmp_path / "preds.jsonl"
    assert main(["predict", "--model", str(out / "model"), "--data", str(dataset_dir), "--split", "test",
                 "--out", str(preds), "--max-samples", "2", "--max-new-tokens", "8"]) == 0
    assert len(preds.read_text().splitlines()) == 2
