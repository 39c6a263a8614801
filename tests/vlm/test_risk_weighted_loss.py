"""``risk_loss_weight``: the tokens after the answer's last risk header weigh more, the loss is the weighted
mean (checked against a per-token loop over log-softmax), and the trainer really uses it."""

from __future__ import annotations

import math

import pytest

from tests.vlm.conftest import tiny_train_config

torch = pytest.importorskip("torch")

HEADER = [7, 8, 9]


def test_the_mask_starts_after_the_last_header_and_only_there():
    from drivemrp.vlm.risk_weighted_loss import risk_section_mask

    labels = torch.tensor([[-100, 7, 8, 9, 1, 2, 7, 8, 9, 3, 4],      # twice: after the second one
                           [-100, -100, 1, 2, 3, 4, 5, 6, 7, 8, 9],    # at the very end: nothing after it
                           [-100, 1, 2, 3, 7, 8, 5, 9, 4, 4, 4]])      # broken up: never
    mask = risk_section_mask(labels, HEADER).tolist()
    assert mask[0] == [False] * 9 + [True, True]
    assert mask[1] == [False] * 11 and mask[2] == [False] * 11


def _reference(logits, labels, weight):
    """Per-token loop: -log softmax of each next token, weight after the last header, weighted mean."""
    total = count = 0.0
    for b in range(labels.shape[0]):
        row = labels[b].tolist()
        starts = [i for i in range(len(row) - len(HEADER) + 1) if row[i:i + len(HEADER)] == HEADER]
        after = starts[-1] + len(HEADER) if starts else math.inf
        for t in range(1, len(row)):
            if row[t] == -100:
                continue
            w = weight if t >= after else 1.0
            total += -w * torch.log_softmax(logits[b, t - 1], -1)[row[t]].item()
            count += w
    return total / count


@pytest.mark.parametrize("weight", [1.0, 7.5])
def test_the_loss_is_the_weighted_token_mean(weight):
    from types import SimpleNamespace

    from drivemrp.vlm.risk_weighted_loss import risk_weighted_loss

    generator = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 12, 16, generator=generator)
    labels = torch.tensor([[-100, -100, 3, 7, 8, 9, 4, 5, 6, 2, -100, -100],
                           [-100, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]])
    value = risk_weighted_loss(HEADER, weight)(SimpleNamespace(logits=logits), labels).item()
    assert value == pytest.approx(_reference(logits, labels, weight), rel=1e-5)
    if weight == 1.0:   # the plain token mean, as torch computes it
        plain = torch.nn.functional.cross_entropy(logits[:, :-1].reshape(-1, 16), labels[:, 1:].reshape(-1)).item()
        assert value == pytest.approx(plain, rel=1e-5)


def test_the_trainer_uses_it_and_the_header_is_found_in_real_answers(tiny_models, dataset_dir, tmp_path):
    from drivemrp.vlm.risk_weighted_loss import risk_header_ids, risk_section_mask
    from drivemrp.vlm.train import build_trainer

    losses = {}
    for weight in (1.0, 20.0):
        config = tiny_train_config(tiny_models["qwen2_5_vl"], dataset_dir, tmp_path / f"w{weight}",
                                   f"risk_loss_weight={weight}", "optim.max_steps=1")
        trainer = build_trainer(config, use_cpu=True)
        batch = next(iter(trainer.get_train_dataloader()))
        header = risk_header_ids(trainer.processing_class.tokenizer)
        found = risk_section_mask(batch["labels"], header).any(-1)
        assert found.all(), "the risk header is not in every answer's labels"
        trainer.model.eval()
        with torch.no_grad():
            losses[weight] = float(trainer.compute_loss(trainer.model, dict(batch)))
    assert losses[1.0] != pytest.approx(losses[20.0], rel=1e-3)
