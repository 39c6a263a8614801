"""``decoder_label_loss_weight``: the positions that predict answer tokens, the per-position loss as a plain loop
computes it, the caught states being what the language-model head reads, the loss summed in with its weight
beside the image-feature loss, and its gradient reaching the decoder's attention and the vision tower."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.vlm.conftest import tiny_train_config

torch = pytest.importorskip("torch")

IGNORE = -100


def test_the_positions_are_those_before_each_answer_token():
    from drivemrp.vlm.decoder_label_loss import answer_prediction_positions

    labels = torch.tensor([[IGNORE, IGNORE, 7, 8, 9, IGNORE],     # answer at 2..4: decided at 1..3
                           [IGNORE, 5, IGNORE, 6, IGNORE, IGNORE],
                           [IGNORE] * 6])
    assert answer_prediction_positions(labels).tolist() == [
        [False, True, True, True, False, False], [True, False, True, False, False, False], [False] * 6]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.integers(2, 9), st.integers(0, 2**16))
def test_the_loss_is_the_mean_cross_entropy_over_the_chosen_positions(rows, steps, seed):
    """Against a loop: every chosen position of a labelled row is one term; unlabelled rows add none."""
    from drivemrp.vlm.decoder_label_loss import per_position_label_loss

    generator = torch.Generator().manual_seed(seed)
    hidden = torch.randn(rows, steps, 3, generator=generator)
    positions = torch.rand(rows, steps, generator=generator) < 0.5
    targets = torch.randint(-1, 5, (rows,), generator=generator)
    targets = torch.where(targets < 0, torch.full_like(targets, IGNORE), targets)
    head = torch.nn.Linear(3, 5)
    terms = [torch.nn.functional.cross_entropy(head(hidden[b, t])[None], targets[b:b + 1])
             for b in range(rows) for t in range(steps) if positions[b, t] and targets[b] != IGNORE]
    loss = per_position_label_loss(hidden, positions, targets, head)
    expected = torch.stack(terms).mean() if terms else torch.tensor(0.0)
    assert torch.allclose(loss, expected, atol=1e-5)


def test_both_label_losses_sum_in_and_the_decoder_term_teaches_attention_and_tower(tiny_models, dataset_dir,
                                                                                    tmp_path):
    from drivemrp.vlm import decoder_label_loss as decoder_loss
    from drivemrp.vlm.train import build_trainer
    from drivemrp.vlm.training_modes import vision_module_names
    from drivemrp.vlm.vision_label_loss import answer_label_indices

    config = tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / "run", "mode=full",
                               "vision_label_loss_weight=2.0", "decoder_label_loss_weight=3.0",
                               "optim.max_steps=1")
    trainer = build_trainer(config, use_cpu=True)
    batch = next(iter(trainer.get_train_dataloader()))
    trainer.model.train()
    total = trainer.compute_loss(trainer.model, dict(batch))
    vision = trainer._metrics["train"]["vision_label_loss"][-1]
    decoder = trainer._metrics["train"]["decoder_label_loss"][-1]
    assert vision > 0 and decoder > 0
    plain = super(type(trainer), trainer).compute_loss(trainer.model, dict(batch))
    trainer.vision_label_catcher.take()
    trainer.decoder_label_catcher.take()
    assert float(total.detach()) == pytest.approx(float(plain.detach()) + 2.0 * vision + 3.0 * decoder, rel=1e-4)

    # A pass that cannot learn (TRL's no-grad metrics pass, eval, generation) catches nothing.
    with torch.no_grad():
        trainer.model(**{key: value for key, value in batch.items() if key != "labels"})
    assert trainer.decoder_label_catcher.take() is None and trainer.vision_label_catcher.take() is None

    # The caught states are what the language-model head reads: its logits are the model's.
    trainer.model.zero_grad()
    outputs = trainer.model(**{key: value for key, value in batch.items() if key != "labels"})
    hidden = trainer.decoder_label_catcher.take()
    trainer.vision_label_catcher.take()
    assert torch.allclose(trainer.model.lm_head(hidden), outputs.logits, atol=1e-5)
    targets = answer_label_indices(batch["labels"], trainer.processing_class.tokenizer)
    term = decoder_loss.per_position_label_loss(hidden, decoder_loss.answer_prediction_positions(batch["labels"]),
                                                targets, trainer.decoder_label_head)
    assert float(term) == pytest.approx(decoder, rel=1e-4)
    term.backward()
    attention = trainer.model.model.language_model.layers[0].self_attn.q_proj.weight
    assert attention.grad is not None and attention.grad.abs().sum() > 0
    visual = trainer.model.get_submodule(vision_module_names(trainer.model)[0])
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in visual.parameters())
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in trainer.model.lm_head.parameters())


def test_the_decoder_head_trains_under_lora_and_is_kept_in_checkpoints_only(tiny_models, dataset_dir, tmp_path):
    """Unlike the image-feature loss, this one has something to teach under plain LoRA (the decoder's adapters);
    its head lands in each checkpoint, not in the adapter."""
    from drivemrp.vlm.decoder_label_loss import HEAD_FILE
    from drivemrp.vlm.train import train

    out = tmp_path / "run"
    summary = train(tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, out, "mode=lora", "eval_split=",
                                      "decoder_label_loss_weight=1.0", "optim.max_steps=2", "save_steps=2"),
                    use_cpu=True)
    assert (out / "checkpoint-2" / HEAD_FILE).is_file()
    assert not list((out / "checkpoint-2").glob("vision_label_head*"))
    logged = [entry["decoder_label_loss"] for entry in summary["log_history"] if "decoder_label_loss" in entry]
    assert logged and all(value > 0 for value in logged)
