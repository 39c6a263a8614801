"""An auxiliary loss that asks the decoder's own states for the risk label: ``train``'s
``decoder_label_loss_weight``.

Why: with the label loss on the image features (:mod:`drivemrp.vlm.vision_label_loss`) the tiny model's
features hold the risk (a linear head reads the five labels from them), yet its decoder still writes the
contact verdict from the text before it: asked to continue the *reference* analysis at the contact sentence, the
0.572 model of bench learnability wrote "runs into" for 12 of 78 collisions and for 27 of 231 samples without
one (the lab notes' learnability runs). Nothing but that one verdict token per sample teaches the decoder's attention to
carry what the pictures show into the text stream. So here a linear head on the decoder's last hidden state
predicts the sample's label at *every* position that predicts an answer token (the generation prompt's last
position and the answer's tokens but the last), and its mean cross-entropy over those positions is added with
this weight: a dense signal, at each step and each answer position, for exactly that pathway. The head is dropped
after training; what stays is a decoder whose states carry the label where it writes the verdicts.

The states come from a forward hook on the decoder (``model.language_model``: Qwen2-VL / 2.5-VL, LLaVA), its
output's ``last_hidden_state`` (after the final norm: what the language-model head reads). The label is read
from the answer tokens as for the image-feature loss.
"""

from __future__ import annotations

from drivemrp.vlm.vision_label_loss import TensorCatcher

IGNORE_INDEX = -100
HEAD_FILE = "decoder_label_head.safetensors"


def answer_prediction_positions(labels):
    """(B, T) bool: the positions whose *next* token is a trained answer token (labels != -100): where the
    decoder's state decides an answer token. ``labels`` (B, T) are the trainer's targets, not shifted."""
    import torch

    following = labels[:, 1:] != IGNORE_INDEX
    return torch.nn.functional.pad(following, (0, 1), value=False)


def per_position_label_loss(hidden, positions, targets, head):
    """Mean cross-entropy of ``head(hidden)`` against each row's label, over the chosen positions of the rows
    that have one. ``hidden`` (B, T, D), ``positions`` (B, T) bool, ``targets`` (B,) long (``IGNORE_INDEX``: no
    label); returns a scalar (0 with a graph where nothing is chosen)."""
    import torch

    chosen = positions & (targets != IGNORE_INDEX)[:, None]
    if not bool(chosen.any()):
        return hidden.sum() * 0.0
    logits = head(hidden[chosen])                                        # (N, labels)
    row_targets = targets[:, None].expand_as(positions)[chosen]          # (N,)
    return torch.nn.functional.cross_entropy(logits, row_targets)


class LastHiddenStateCatcher(TensorCatcher):
    """A forward hook keeping the decoder's output ``last_hidden_state``."""

    def __init__(self, decoder):
        super().__init__(decoder.register_forward_hook(self))

    def __call__(self, module, args, output):
        self.keep(output[0] if isinstance(output, tuple) else output.last_hidden_state)
        return None
