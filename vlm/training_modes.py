"""What a training run may change: LoRA on the language model, LoRA plus the vision side trained fully, or
every weight.

- ``lora``: adapters on the language model's linear layers; the vision tower and projector stay frozen.
  The paper's setting for a pretrained checkpoint, whose vision features already mean something.
- ``lora_vision``: the same adapters, and the vision tower and the projector trained in full (PEFT's
  ``modules_to_save``: their trained copies are saved inside the adapter folder). A random or weak vision
  tower can then learn visual features; frozen, it never could.
- ``full``: every weight trained, no adapter; the trained model is saved as a plain model folder. What a
  tiny random model needs (a LoRA on random weights has little to adapt).
"""

from __future__ import annotations

from typing import Literal

TrainingMode = Literal["lora", "lora_vision", "full"]
TRAINING_MODES: tuple[str, ...] = ("lora", "lora_vision", "full")

# The vision tower and projector modules of the architectures transformers names this way: Qwen2-VL /
# Qwen2.5-VL / Qwen3-VL (``visual``, its merger is the projector), LLaVA and its kin (``vision_tower``,
# ``multi_modal_projector``), Idefics3 / SmolVLM (``vision_model``, ``connector``), InternVL (``mlp1``).
VISION_MODULE_NAMES = ("visual", "vision_tower", "vision_model", "multi_modal_projector", "mm_projector",
                       "connector", "mlp1")


def vision_module_names(model) -> list[str]:
    """The dotted names of ``model``'s vision tower and projector modules (``model.visual``, ...)."""
    found = []
    for name, module in model.named_modules():
        leaf = name.rsplit(".", 1)[-1]
        if leaf in VISION_MODULE_NAMES and not any(name.startswith(parent + ".") for parent in found):
            found.append(name)
    return found


def peft_config_for(mode: str, lora, model):
    """The ``peft.LoraConfig`` of a mode (None for ``full``); ``lora`` is the config's LoRA section."""
    if mode not in TRAINING_MODES:
        raise ValueError(f"training mode {mode!r}: expected one of {', '.join(TRAINING_MODES)}")
    if mode == "full":
        return None
    from peft import LoraConfig

    modules_to_save = None
    if mode == "lora_vision":
        modules_to_save = vision_module_names(model)
        if not modules_to_save:
            raise ValueError(f"{type(model).__name__}: no vision tower or projector module found (looked for "
                             f"{', '.join(VISION_MODULE_NAMES)}); use mode lora or full")
    return LoraConfig(r=lora.r, lora_alpha=lora.alpha, lora_dropout=lora.dropout, target_modules=lora.target_modules,
                      modules_to_save=modules_to_save, task_type="CAUSAL_LM")


def parameter_counts(model) -> dict[str, int]:
    """``{"trainable": n, "total": n}`` parameters of a (possibly PEFT-wrapped) model."""
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    return {"trainable": int(trainable), "total": int(sum(p.numel() for p in model.parameters()))}
