"""An auxiliary loss that asks the pictures for the risk label directly: ``train``'s ``vision_label_loss_weight``.

Why: in SFT the vision tower learns only through the few answer tokens that need the pictures (whether a road
user is hit, whether the crossed line is solid), a handful of a ~150-token caption. A tiny random model's tower
then never learns the scene facts in a CPU budget, although the same tower, asked for the label through a
linear head on its pooled tokens, reads the five labels at 0.67 in 5 CPU minutes (the lab notes' learnability runs). So, beside the language-model loss, a linear head on the pooled image features the language model
receives predicts the sample's label, and its cross-entropy is added with this weight: the tower is taught the
risk's causes directly and the decoder only has to learn to say what its features hold.

Where the features come from: a forward pre-hook on the language model catches its ``inputs_embeds`` (the image
features already scattered into the token embeddings), so it works for any VLM whose decoder takes them
(Qwen2-VL / 2.5-VL, LLaVA); the image-token positions are found in ``input_ids``. Each image of a sample (the
contiguous runs of image tokens, in order: BEV, then front view) is mean-pooled and the head sees them side by
side. The label is read from the answer tokens themselves (``labels``, decoded and parsed by the metric's own
parser), so the data collator needs no extra column; a sample whose answer names no label adds nothing.

The trainer that carries this loss and, where ``decoder_label_loss_weight`` is on, the one on the decoder's
answer states (:mod:`drivemrp.vlm.decoder_label_loss`) is :mod:`drivemrp.vlm.label_loss_trainer`.

The head is a training aid, not part of the model: it is not saved with the model or the adapter (its weights
go into each checkpoint folder as ``vision_label_head.safetensors`` so a resumed run continues it).
"""

from __future__ import annotations

from drivemrp.risk_labels import LABELS_IN_ORDER

HEAD_FILE = "vision_label_head.safetensors"
MAX_IMAGES_PER_SAMPLE = 2   # BEV and front view: what our datasets carry
IGNORE_INDEX = -100


def image_slots(input_ids, image_token_id: int, max_images: int = MAX_IMAGES_PER_SAMPLE):
    """(B, T) long: which image of its row (0, 1, ...) each image token belongs to, -1 elsewhere (and for the
    images past ``max_images``). Images are the contiguous runs of ``image_token_id`` in a row."""
    import torch

    is_image = input_ids == image_token_id
    starts = is_image & ~torch.nn.functional.pad(is_image, (1, 0))[:, :-1]
    slot = torch.cumsum(starts.long(), dim=1) - 1
    return torch.where(is_image & (slot < max_images), slot, torch.full_like(slot, -1))


def pooled_image_features(inputs_embeds, slots, max_images: int = MAX_IMAGES_PER_SAMPLE):
    """(B, max_images * D): each row's images mean-pooled, side by side (zeros for an image a row lacks).
    ``inputs_embeds`` (B, T, D), ``slots`` (B, T) from :func:`image_slots`."""
    import torch

    B, T, D = inputs_embeds.shape
    one_hot = torch.nn.functional.one_hot(slots.clamp(min=0), max_images).to(inputs_embeds.dtype)
    one_hot = one_hot * (slots >= 0).unsqueeze(-1).to(inputs_embeds.dtype)            # (B, T, K)
    sums = torch.einsum("btk,btd->bkd", one_hot, inputs_embeds)                          # (B, K, D)
    counts = one_hot.sum(1).clamp(min=1.0).unsqueeze(-1)                                 # (B, K, 1)
    return (sums / counts).reshape(B, max_images * D)


def answer_label_indices(labels, tokenizer):
    """(B,) long: the index in ``LABELS_IN_ORDER`` of the label each row's answer names, ``IGNORE_INDEX``
    where it names none. ``labels`` (B, T) are the trainer's targets (-100 outside the answer)."""
    import torch

    from drivemrp.label_parser import parse_risk_label

    out = []
    for row in labels.tolist():
        text = tokenizer.decode([token for token in row if token != IGNORE_INDEX], skip_special_tokens=True)
        label = parse_risk_label(text)
        out.append(LABELS_IN_ORDER.index(label) if label in LABELS_IN_ORDER else IGNORE_INDEX)
    return torch.tensor(out, dtype=torch.long, device=labels.device)


def language_model_of(model):
    """The decoder that takes ``inputs_embeds`` inside a (possibly PEFT-wrapped) VLM: ``language_model`` on the
    model or on its inner ``model`` (transformers' VLMs), PEFT's wrappers forwarding to both."""
    base = model.get_base_model() if hasattr(model, "get_base_model") else model    # PEFT: the wrapped VLM
    for inner in (model, getattr(model, "model", None), base, getattr(base, "model", None)):
        decoder = getattr(inner, "language_model", None) if inner is not None else None
        if decoder is not None and hasattr(decoder, "register_forward_pre_hook"):
            return decoder
    raise ValueError(f"{type(model).__name__}: no language_model module taking inputs_embeds found; the label "
                     f"loss needs a VLM whose decoder is model.language_model")


def feature_width(model) -> int:
    decoder = language_model_of(model)
    return int(decoder.get_input_embeddings().embedding_dim)


def make_head(width: int, *, seed: int, max_images: int = MAX_IMAGES_PER_SAMPLE):
    """The linear head: (B, max_images * width) -> (B, len(LABELS_IN_ORDER)) logits, seeded."""
    import torch

    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    head = torch.nn.Linear(max_images * width, len(LABELS_IN_ORDER))
    torch.random.set_rng_state(generator_state)
    return head


class TensorCatcher:
    """Keeps the last tensor a hook on the decoder caught (with its graph), for the label losses to take.

    Only passes that can learn are caught: TRL's extra no-grad metrics pass, eval and generation leave the
    training tensors alone (and hold none of their own). Subclasses register the hook and say what to keep."""

    def __init__(self, handle):
        self.caught = None
        self.handle = handle

    def keep(self, tensor) -> None:
        import torch

        if torch.is_grad_enabled():
            self.caught = tensor

    def take(self):
        caught, self.caught = self.caught, None
        return caught

    def remove(self) -> None:
        self.handle.remove()


class InputsEmbedsCatcher(TensorCatcher):
    """A forward pre-hook keeping the ``inputs_embeds`` the decoder was given."""

    def __init__(self, decoder):
        super().__init__(decoder.register_forward_pre_hook(self, with_kwargs=True))

    def __call__(self, module, args, kwargs):
        self.keep(kwargs.get("inputs_embeds"))
        return None
