"""``vision_label_loss_weight``: image tokens found per image, pooled as a plain loop would, the label read
from the answer tokens, the loss's gradient reaching the vision tower, and a trained model saved without the
head (it loads in stock transformers) while a checkpoint keeps it for a resume."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.vlm.conftest import tiny_train_config

torch = pytest.importorskip("torch")

IMAGE = 5


def test_image_slots_number_the_runs_of_image_tokens():
    from drivemrp.vlm.vision_label_loss import image_slots

    ids = torch.tensor([[1, 5, 5, 2, 5, 5, 5, 3, 5, 4],     # three images: the third is past max_images=2
                        [5, 5, 1, 1, 1, 1, 1, 1, 1, 1],     # one image, at the very start
                        [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]])    # none
    assert image_slots(ids, IMAGE, max_images=2).tolist() == [
        [-1, 0, 0, -1, 1, 1, 1, -1, -1, -1], [0, 0] + [-1] * 8, [-1] * 10]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.sampled_from([1, 2, IMAGE]), min_size=1, max_size=14), min_size=1, max_size=4),
       st.integers(0, 2**16))
def test_pooling_is_the_mean_of_each_images_tokens(rows, seed):
    """Against a loop over the tokens: each contiguous run of image tokens is one image, mean-pooled; images a row
    lacks are zeros."""
    from drivemrp.vlm.vision_label_loss import image_slots, pooled_image_features

    width = max(len(row) for row in rows)
    ids = torch.tensor([row + [1] * (width - len(row)) for row in rows])
    embeds = torch.randn(len(rows), width, 3, generator=torch.Generator().manual_seed(seed))
    pooled = pooled_image_features(embeds, image_slots(ids, IMAGE, 2), 2)
    for b, row in enumerate(ids.tolist()):
        runs, previous = [], False
        for t, token in enumerate(row):
            if token == IMAGE and not previous:
                runs.append([])
            if token == IMAGE:
                runs[-1].append(t)
            previous = token == IMAGE
        for k in range(2):
            expected = embeds[b, runs[k]].mean(0) if k < len(runs) else torch.zeros(3)
            assert torch.allclose(pooled[b, 3 * k:3 * k + 3], expected, atol=1e-6)


def test_the_label_is_read_from_the_answer_tokens(tiny_models):
    from drivemrp.risk_labels import LABELS_IN_ORDER
    from drivemrp.vlm.processors import load_processor
    from drivemrp.vlm.vision_label_loss import IGNORE_INDEX, answer_label_indices

    tokenizer = load_processor(str(tiny_models["qwen2_5_vl"])).tokenizer
    rows = []
    for answer in ("#Trajectory risk: It would hit vehicle 3. The risk is collision.",
                   "#Trajectory risk: The risk is illegal lane change.",
                   "#Scene description: a road."):
        prompt = tokenizer("The risk is abnormal deceleration. ", add_special_tokens=False)["input_ids"]
        target = tokenizer(answer, add_special_tokens=False)["input_ids"]
        rows.append([IGNORE_INDEX] * len(prompt) + target)   # the prompt's label words are not the answer's
    width = max(len(row) for row in rows)
    labels = torch.tensor([row + [IGNORE_INDEX] * (width - len(row)) for row in rows])
    assert answer_label_indices(labels, tokenizer).tolist() == [
        LABELS_IN_ORDER.index("collision"), LABELS_IN_ORDER.index("illegal_lane_change"), IGNORE_INDEX]


@pytest.mark.parametrize("arch", ["qwen2_5_vl", "llava"])
def test_the_label_loss_reaches_the_vision_tower_and_changes_the_loss(arch, tiny_models, dataset_dir, tmp_path):
    """On a real batch of each tiny model: the trainer's loss is the SFT loss plus weight x the head's
    cross-entropy, and that term alone has a gradient in the vision tower's weights."""
    from drivemrp.vlm.train import build_trainer
    from drivemrp.vlm.training_modes import vision_module_names

    config = tiny_train_config(tiny_models[arch], dataset_dir, tmp_path / "run", "mode=full",
                               "vision_label_loss_weight=2.0", "optim.max_steps=1")
    trainer = build_trainer(config, use_cpu=True)
    batch = next(iter(trainer.get_train_dataloader()))
    trainer.model.train()
    total = trainer.compute_loss(trainer.model, dict(batch))
    extra = trainer._metrics["train"]["vision_label_loss"][-1]
    assert extra > 0
    plain = super(type(trainer), trainer).compute_loss(trainer.model, dict(batch))
    trainer.vision_label_catcher.take()
    assert float(total) == pytest.approx(float(plain) + 2.0 * extra, rel=1e-4)

    # The head's term alone, through the caught decoder inputs: its gradient reaches the tower, not the LM head.
    from drivemrp.vlm.vision_label_loss import answer_label_indices, image_slots, pooled_image_features

    trainer.model.zero_grad()
    trainer.model(**{key: value for key, value in batch.items() if key != "labels"})
    embeds = trainer.vision_label_catcher.take()
    slots = image_slots(batch["input_ids"], trainer.vision_label_image_token_id)
    targets = answer_label_indices(batch["labels"], trainer.processing_class.tokenizer)
    assert (targets >= 0).all()
    torch.nn.functional.cross_entropy(trainer.vision_label_head(pooled_image_features(embeds, slots)),
                                      targets).backward()
    visual = trainer.model.get_submodule(vision_module_names(trainer.model)[0])
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in visual.parameters())
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in trainer.model.lm_head.parameters())


def test_the_head_is_left_out_of_the_model_and_kept_in_checkpoints(tiny_models, dataset_dir, tmp_path):
    import json

    from safetensors import safe_open
    from transformers import AutoModelForImageTextToText

    from drivemrp.vlm.train import train
    from drivemrp.vlm.vision_label_loss import HEAD_FILE

    out = tmp_path / "run"
    summary = train(tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, out, "mode=full", "eval_split=",
                                      "vision_label_loss_weight=1.0", "optim.max_steps=4", "save_steps=2",
                                      "optim.learning_rate=0.001"), use_cpu=True)
    with safe_open(str(out / "model" / "model.safetensors"), "pt") as saved:
        assert not [key for key in saved.keys() if "head" in key and "lm_head" not in key]
    model, loading = AutoModelForImageTextToText.from_pretrained(summary["predict_model"], output_loading_info=True)
    assert not loading["unexpected_keys"] and not loading["missing_keys"]
    assert (out / "checkpoint-4" / HEAD_FILE).is_file()
    logged = [entry["vision_label_loss"] for entry in summary["log_history"] if "vision_label_loss" in entry]
    assert logged and all(value > 0 for value in logged)
    json.dumps(summary, default=str)


def test_plain_lora_is_refused_with_the_reason_when_the_config_is_read(tiny_models, dataset_dir, tmp_path):
    from drivemrp.errors import DriveMRPError

    # Refused with the config, before any model is loaded: the combination can never train the tower.
    with pytest.raises(DriveMRPError, match="vision tower is frozen under lora"):
        tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run", "mode=lora",
                          "vision_label_loss_weight=1.0")
