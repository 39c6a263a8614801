"""A loss that weighs the answer's risk section more: ``train``'s ``risk_loss_weight``.

The caption is about 150 tokens and the risk a handful at its end; with the plain token-mean loss a model
learns to describe scenes long before it learns the risk (the tiny model's curves showed it). Here every
trained token after the answer's last ``#Trajectory risk:`` header counts ``weight`` times, the rest once,
and the loss is the weighted mean, so its scale stays comparable. The header is found in the labels
themselves (the token ids of the header as the tokenizer writes it), so no extra column is needed; a sample
without it is weighted 1 throughout.
"""

from __future__ import annotations

from drivemrp.caption_format import SECTIONS

IGNORE_INDEX = -100


def risk_header_ids(tokenizer) -> list[int]:
    """The token ids of the risk section's header, as they appear at the start of a caption line."""
    header = SECTIONS[-1]
    return list(tokenizer(header, add_special_tokens=False)["input_ids"])


def risk_section_mask(labels, header_ids: list[int]):
    """(B, T) bool: the positions after the last occurrence of ``header_ids`` in each row of ``labels``."""
    import torch

    size = len(header_ids)
    B, T = labels.shape
    if T < size or not size:
        return torch.zeros_like(labels, dtype=torch.bool)
    header = torch.as_tensor(header_ids, device=labels.device)
    windows = labels.unfold(1, size, 1)                                      # (B, T - size + 1, size)
    found = (windows == header).all(-1)                                      # (B, T - size + 1)
    starts = torch.arange(found.shape[1], device=labels.device)
    last = torch.where(found, starts, torch.full_like(starts, -1)).max(-1).values   # (B,) -1: none
    positions = torch.arange(T, device=labels.device)
    return (last[:, None] >= 0) & (positions[None, :] >= last[:, None] + size)


def risk_weighted_loss(header_ids: list[int], weight: float):
    """A ``compute_loss_func(outputs, labels, num_items_in_batch)`` for the (Hugging Face / TRL) trainer."""
    import torch
    import torch.nn.functional as F

    def loss(outputs, labels, num_items_in_batch=None):
        logits = outputs.logits[:, :-1].float()
        target = labels[:, 1:]
        trained = target != IGNORE_INDEX
        per_token = F.cross_entropy(logits.transpose(1, 2), target.clamp(min=0), reduction="none")
        weights = torch.where(risk_section_mask(target, header_ids) & trained, float(weight), 1.0) * trained
        return (per_token * weights).sum() / weights.sum().clamp(min=1.0)

    return loss
