"""Processors and models from a folder or hub id, with the fixes this stack needs and clear errors.

Without torchvision, ``Qwen2_5_VLProcessor`` cannot be built or reloaded (it
insists on a video processor) and ``AutoProcessor`` then silently returns
only the tokenizer, which makes TRL treat the model as text-only. We register
an image-only subclass for Qwen2.5-VL configs in that case, before any
``AutoProcessor`` call, and load Qwen2.5-VL folders with it; with torchvision
present nothing is changed.

What we save is stock either way: the image-only class writes its files as
``Qwen2_5_VLProcessor`` would (that class name, a video processor entry with
Qwen2-VL's video defaults on the image processor's patch and merge sizes), so
a folder we write loads in stock transformers, LLaMA-Factory or a plain TRL
script without importing drivemrp.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import logging
from pathlib import Path

from drivemrp.errors import DriveMRPError

log = logging.getLogger(__name__)
_REGISTERED = False


@functools.lru_cache(maxsize=1)
def image_only_qwen_processor_class():
    """Qwen2.5-VL's processor class without the video processor (built lazily: transformers is heavy)."""
    from transformers.models.qwen2_5_vl.processing_qwen2_5_vl import Qwen2_5_VLProcessor

    class ImageOnlyQwen2_5_VLProcessor(Qwen2_5_VLProcessor):
        """Qwen2.5-VL's processor without the video processor (images only)."""

        attributes = ["image_processor", "tokenizer"]

        def __init__(self, image_processor=None, tokenizer=None, chat_template=None, **kwargs):
            kwargs.pop("video_processor", None)
            super().__init__(image_processor=image_processor, tokenizer=tokenizer, video_processor=None,
                             chat_template=chat_template, **kwargs)

        def save_pretrained(self, save_directory, *args, **kwargs):
            out = super().save_pretrained(save_directory, *args, **kwargs)
            write_stock_qwen_processor_files(Path(save_directory), self.image_processor)
            return out

    return ImageOnlyQwen2_5_VLProcessor


STOCK_QWEN_PROCESSOR = "Qwen2_5_VLProcessor"


def stock_qwen_video_processor(image_processor) -> dict:
    """The ``video_processor`` entry ``Qwen2_5_VLProcessor`` saves: Qwen2-VL's video processor defaults (its
    class attributes in transformers 5.27, ``models/qwen2_vl/video_processing_qwen2_vl.py``) on the image
    processor's patch and merge sizes and normalisation, so images and video frames are cut alike."""
    return {"video_processor_type": "Qwen2VLVideoProcessor", "processor_class": STOCK_QWEN_PROCESSOR,
            "do_resize": True, "do_rescale": True, "do_normalize": True, "do_convert_rgb": True,
            "do_sample_frames": False, "resample": 3, "rescale_factor": 1 / 255,
            "image_mean": list(image_processor.image_mean), "image_std": list(image_processor.image_std),
            "size": {"shortest_edge": 128 * 28 * 28, "longest_edge": 28 * 28 * 768},
            "patch_size": int(image_processor.patch_size), "merge_size": int(image_processor.merge_size),
            "temporal_patch_size": int(image_processor.temporal_patch_size), "min_frames": 4, "max_frames": 768}


def write_stock_qwen_processor_files(folder: Path, image_processor) -> None:
    """Rewrite a saved image-only Qwen2.5-VL processor's files to name the stock class (and carry its video
    processor entry): every JSON file of the folder that names a processor class."""
    from drivemrp.atomic_io import atomic_write_text

    for path in sorted(folder.glob("*.json")):
        if path.name in ("config.json", "tokenizer.json", "generation_config.json", "adapter_config.json"):
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if not isinstance(data, dict) or "processor_class" not in data:
            continue
        data["processor_class"] = STOCK_QWEN_PROCESSOR
        if path.name == "processor_config.json":
            for entry in data.values():
                if isinstance(entry, dict) and "processor_class" in entry:
                    entry["processor_class"] = STOCK_QWEN_PROCESSOR
            data.setdefault("video_processor", stock_qwen_video_processor(image_processor))
        atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def register_processors() -> None:
    """Register the image-only Qwen2.5-VL processor where torchvision is missing (idempotent)."""
    global _REGISTERED
    if _REGISTERED:
        return
    _REGISTERED = True
    if importlib.util.find_spec("torchvision") is not None:
        return
    from transformers import AutoProcessor, Qwen2_5_VLConfig

    cls = image_only_qwen_processor_class()
    AutoProcessor.register(Qwen2_5_VLConfig, cls, exist_ok=True)


def _model_type(path: str) -> str | None:
    config = Path(path) / "config.json"
    if config.is_file():
        try:
            return json.loads(config.read_text(encoding="utf-8")).get("model_type")
        except (OSError, ValueError):
            raise DriveMRPError(f"{config}: unreadable model config") from None
    return None


def _processor_class(path: str) -> str | None:
    """The processor class a local folder's files name (None: none named, or not a local folder)."""
    for name in ("processor_config.json", "preprocessor_config.json", "tokenizer_config.json"):
        file = Path(path) / name
        if file.is_file():
            try:
                value = json.loads(file.read_text(encoding="utf-8")).get("processor_class")
            except (OSError, ValueError, AttributeError):
                continue
            if value:
                return value
    return None


def check_model_source(path: str) -> None:
    """A local folder must exist and hold a config.json; anything else is taken as a hub id."""
    local = Path(path)
    if local.exists() or path.startswith((".", "/", "~")) or path.count("/") > 1:
        if not local.is_dir():
            raise DriveMRPError(f"{path}: model folder not found")
        if not (local / "config.json").is_file():
            raise DriveMRPError(f"{path}: no config.json; expected a Hugging Face model folder "
                                f"(make a tiny one with 'drivemrp vlm tiny')")


PROCESSOR_FILES = ("processor_config.json", "preprocessor_config.json")


def has_processor_files(folder: str | Path | None) -> bool:
    """Whether a folder (a model, or an adapter saved by ``drivemrp train``) holds a processor of its own."""
    return folder is not None and any((Path(folder) / name).is_file() for name in PROCESSOR_FILES)


def load_processor(path: str, *, padding_side: str | None = None):
    """The processor of a model folder or hub id, or of an adapter folder that carries one (``drivemrp train``
    saves the processor it trained with, image pixel budget included); it must have an image processor and a
    chat template."""
    register_processors()
    if not has_processor_files(path):
        check_model_source(path)
    from transformers import AutoProcessor

    # A Qwen2.5-VL folder names the stock class (ours write it so too); without torchvision that class cannot be
    # built, so the image-only one reads the same files.
    loader = AutoProcessor
    if importlib.util.find_spec("torchvision") is None and _processor_class(path) == STOCK_QWEN_PROCESSOR:
        loader = image_only_qwen_processor_class()
    try:
        processor = loader.from_pretrained(path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DriveMRPError(f"{path}: cannot load a processor ({type(exc).__name__}: {exc})") from None
    if not hasattr(processor, "image_processor"):
        raise DriveMRPError(f"{path}: has a tokenizer but no image processor (processor_config.json / "
                            f"preprocessor_config.json); a vision-language model needs both")
    if not getattr(processor, "chat_template", None) and not getattr(processor.tokenizer, "chat_template", None):
        raise DriveMRPError(f"{path}: no chat template (chat_template.jinja); set one before training")
    if padding_side is not None:
        processor.tokenizer.padding_side = padding_side
    return processor


def resolve_precision(dtype: str, attention: str) -> tuple[object, str, list[str]]:
    """``(torch dtype, attention implementation, fallback notes)`` for what this machine supports."""
    import torch

    notes = []
    if dtype == "bf16":
        if torch.cuda.is_available() and not torch.cuda.is_bf16_supported():
            notes.append("bf16 requested but this GPU does not support it: using fp16")
            torch_dtype = torch.float16
        elif not torch.cuda.is_available():
            notes.append("bf16 requested on a CPU machine: using fp32 (bf16 matmuls on CPU are slow and lossy)")
            torch_dtype = torch.float32
        else:
            torch_dtype = torch.bfloat16
    elif dtype == "fp16":
        torch_dtype = torch.float16 if torch.cuda.is_available() else torch.float32
        if not torch.cuda.is_available():
            notes.append("fp16 requested on a CPU machine: using fp32")
    else:
        torch_dtype = torch.float32
    if attention == "flash_attention_2" and (importlib.util.find_spec("flash_attn") is None
                                             or not torch.cuda.is_available()):
        notes.append("flash_attention_2 requested but flash-attn (or a GPU) is not available: using sdpa")
        attention = "sdpa"
    return torch_dtype, attention, notes


def load_model(path: str, *, dtype: str = "fp32", attention: str = "sdpa"):
    """Any ``AutoModelForImageTextToText``; returns ``(model, notes)`` where notes list the fallbacks used."""
    check_model_source(path)
    from transformers import AutoModelForImageTextToText

    torch_dtype, attention, notes = resolve_precision(dtype, attention)
    for note in notes:
        log.warning(note)
    try:
        model = AutoModelForImageTextToText.from_pretrained(path, dtype=torch_dtype, attn_implementation=attention)
    except ValueError as exc:
        kind = _model_type(path)
        if kind and ("Unrecognized" in str(exc) or "not supported" in str(exc) or kind in str(exc)):
            raise DriveMRPError(f"{path}: architecture '{kind}' is not an image-text-to-text model this "
                                f"transformers knows ({exc})") from None
        raise DriveMRPError(f"{path}: cannot load the model ({exc})") from None
    except (OSError, KeyError) as exc:
        raise DriveMRPError(f"{path}: cannot load the model ({type(exc).__name__}: {exc})") from None
    return model, notes


def set_image_pixels(processor, *, min_pixels: int = 0, max_pixels: int = 0, where: str = "the config") -> None:
    """Bound each image's pixels (0 = the processor's own) for processors that resize to a pixel budget
    (Qwen2-VL / Qwen2.5-VL: each 28 x 28 px becomes one visual token after the 2 x 2 merge). A processor with
    a fixed input size (CLIP: the vision tower's position embeddings fix it) is refused with the reason."""
    if not (min_pixels or max_pixels):
        return
    image_processor = processor.image_processor
    size = getattr(image_processor, "size", None)

    def edge(name):   # a plain dict or transformers' SizeDict
        return size.get(name) if isinstance(size, dict) else getattr(size, name, None)

    # Pixel-budget processors (Qwen-VL) keep the budget in size's edges; a fixed-size one (CLIP) has no longest.
    if edge("longest_edge") is None or edge("shortest_edge") is None or not hasattr(image_processor, "merge_size"):
        raise DriveMRPError(f"{where}: set, but {type(image_processor).__name__} resizes to a fixed size "
                            f"({size}), not to a pixel budget; set them to 0 for this model")
    low = min_pixels or edge("shortest_edge")
    high = max_pixels or edge("longest_edge")
    if low > high:
        raise DriveMRPError(f"{where}: image_min_pixels {low} > image_max_pixels {high}")
    image_processor.size = {"shortest_edge": int(low), "longest_edge": int(high)}
    for name, value in (("min_pixels", low), ("max_pixels", high)):
        if hasattr(image_processor, name):
            setattr(image_processor, name, int(value))


def image_token_id(processor) -> int:
    """The id of the token an image's features fill (``<|image_pad|>``, ``<image>``)."""
    for attribute in ("image_token_id",):
        value = getattr(processor, attribute, None)
        if isinstance(value, int):
            return value
    token = getattr(processor, "image_token", None) or "<image>"
    return processor.tokenizer.convert_tokens_to_ids(token)


def tokens_per_image(processor, width_px: int, height_px: int) -> int:
    """How many tokens one ``width_px`` x ``height_px`` image becomes in the language model's input."""
    from PIL import Image

    messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": "x"}]}]
    text = processor.apply_chat_template(messages, tokenize=False, add_generation_prompt=False)
    image = Image.new("RGB", (width_px, height_px), (128, 128, 128))
    ids = processor(text=[text], images=[[image]], return_tensors="pt")["input_ids"][0]
    return int((ids == image_token_id(processor)).sum())
