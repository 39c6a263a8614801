"""Risk-only answers for a share of the training samples: which samples, what they are given, and what the
trainer then supervises."""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.label_parser import parse_risk_label
from drivemrp.vlm.answer_mix import caption_risk_section, takes_risk_only_answer, training_answer
from drivemrp.vlm.inputs import InputConfig, read_split_rows

CAPTION = ("#Scene description: A straight road with 2 lanes.\n"
           "#Trajectory analysis: The plan slows down from 9.0 to 0.0 m/s. Its peak deceleration is 6.10 m/s².\n"
           "#Trajectory risk: It brakes beyond the comfort limit. The risk is abnormal deceleration.\n")


def test_the_risk_section_is_the_captions_tail_from_its_last_header():
    assert caption_risk_section(CAPTION) == ("#Trajectory risk: It brakes beyond the comfort limit. "
                                     "The risk is abnormal deceleration.\n")
    assert caption_risk_section("no header here") is None
    twice = "#Trajectory risk: draft. #Trajectory risk: final. The risk is collision."
    assert caption_risk_section(twice) == "#Trajectory risk: final. The risk is collision."


def test_the_share_chosen_is_the_share_asked_for_and_the_choice_is_fixed():
    ids = [f"procedural-s0-{k:07d}--collision--c{k % 97:04d}" for k in range(20000)]
    for share in (0.1, 0.3, 0.7):
        chosen = [takes_risk_only_answer(i, share, seed=0) for i in ids]
        assert abs(sum(chosen) / len(ids) - share) < 0.015                  # binomial sd at n=20000: < 0.004
        assert chosen == [takes_risk_only_answer(i, share, seed=0) for i in ids]
    other_seed = [takes_risk_only_answer(i, 0.3, seed=1) for i in ids]
    assert other_seed != [takes_risk_only_answer(i, 0.3, seed=0) for i in ids]
    assert not any(takes_risk_only_answer(i, 0.0, seed=0) for i in ids)
    assert all(takes_risk_only_answer(i, 1.0, seed=0) for i in ids)


@settings(max_examples=200, deadline=None)
@given(sample_id=st.text(min_size=1, max_size=40), low=st.floats(0.0, 1.0), high=st.floats(0.0, 1.0),
       seed=st.integers(0, 2**31 - 1))
def test_a_sample_chosen_at_a_share_stays_chosen_at_any_larger_share(sample_id, low, high, seed):
    low, high = min(low, high), max(low, high)
    if takes_risk_only_answer(sample_id, low, seed):
        assert takes_risk_only_answer(sample_id, high, seed)


def test_training_answer_keeps_the_label_and_leaves_headerless_captions_whole():
    assert training_answer("x", CAPTION, 1.0, 0) == caption_risk_section(CAPTION)
    assert training_answer("x", CAPTION, 0.0, 0) == CAPTION
    assert training_answer("x", "The risk is collision.", 1.0, 0) == "The risk is collision."
    assert parse_risk_label(training_answer("x", CAPTION, 1.0, 0)) == parse_risk_label(CAPTION)


def test_the_split_reader_cuts_the_chosen_answers_only(dataset_dir):
    records = {r["id"]: r for r in map(json.loads, (dataset_dir / "train.jsonl").read_text().splitlines())}
    whole = {r["id"]: r for r in read_split_rows(dataset_dir, "train", InputConfig())}
    mixed = read_split_rows(dataset_dir, "train", InputConfig(), risk_only_share=0.5, seed=3)
    cut = 0
    for row in mixed:
        caption = records[row["id"]]["messages"][1]["content"][0]["text"]
        answer = row["messages"][1]["content"][0]["text"]
        if takes_risk_only_answer(row["id"], 0.5, 3):
            cut += 1
            assert answer.startswith("#Trajectory risk:") and caption.endswith(answer) and answer != caption
        else:
            assert answer == caption
        assert parse_risk_label(answer) == row["label"]
        # The prompt and the pictures are the same whatever the answer.
        assert row["messages"][0] == whole[row["id"]]["messages"][0] and row["images"] == whole[row["id"]]["images"]
    assert 0 < cut < len(mixed)


def test_the_trainer_supervises_the_risk_section_alone_for_the_chosen_samples(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.train import build_trainer

    from .conftest import tiny_train_config

    config = tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run", "risk_only_answer_share=1.0")
    trainer = build_trainer(config, use_cpu=True)
    batch = next(iter(trainer.get_train_dataloader()))
    tokenizer = trainer.processing_class.tokenizer
    for ids, labels in zip(batch["input_ids"], batch["labels"], strict=True):
        text = tokenizer.decode(ids[labels != -100])
        assert text.startswith("#Trajectory risk:") and "#Scene description:" not in text
        assert parse_risk_label(text) is not None
    # The evaluation split keeps whole answers.
    answer = trainer.eval_dataset[0]["messages"][1]["content"][0]["text"]
    assert answer.startswith("#Scene description:")
