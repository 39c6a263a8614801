"""Tiny random-initialised VLMs with real processors, built offline (tests, the quickstart, benches).

``qwen2_5_vl``: Qwen2.5-VL's architecture (windowed ViT with 2x2 patch merging,
M-RoPE decoder) at toy sizes, with Qwen's chat template from TRL and Qwen's
special tokens in Qwen's order. ``llava``: a CLIP vision tower, an MLP projector
and a Llama decoder, with its own chat template: a second family, so nothing
in training or prediction may be Qwen-specific.

The vocabulary is a byte-level BPE trained on the dataset's own prompt and
captions (about 1k tokens: steps are ~20x faster than with Qwen's 151,936-wide
vocabulary); with no dataset, on a built-in corpus of the caption wording.
Weights use a wider init (0.1) than the 0.02 of real checkpoints so that a LoRA
on a random model can move the loss within a few CPU steps.

Image size: the Qwen processor keeps each image within ``TINY_QWEN_MAX_PIXELS``
(256 x 448 px, the BEV's own size): 144 visual tokens per BEV or front view, so
a 3 px trajectory and the agents survive (at 112 x 112 px the
path falls below one pixel). LLaVA's CLIP tower takes a fixed 112 x 112 px.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.dataset_format import iter_jsonl_records
from drivemrp.errors import DriveMRPError
from drivemrp.prompts import BevMarks, risk_prompt
from drivemrp.risk_labels import LABEL_WORDS

ARCHITECTURES = ("qwen2_5_vl", "llava")
TINY_QWEN_MIN_PIXELS = 56 * 56
TINY_QWEN_MAX_PIXELS = 256 * 448
QWEN_SPECIAL_TOKENS = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|object_ref_start|>", "<|object_ref_end|>",
                       "<|box_start|>", "<|box_end|>", "<|quad_start|>", "<|quad_end|>", "<|vision_start|>",
                       "<|vision_end|>", "<|vision_pad|>", "<|image_pad|>", "<|video_pad|>"]
# Our LLaVA template: ChatML turns, one <image> per image item, the assistant turn inside generation markers
# so that TRL's assistant_only_loss can mask everything else.
LLAVA_CHAT_TEMPLATE = (
    "{% for message in messages %}{{ '<|im_start|>' + message['role'] + '\\n' }}"
    "{% if message['role'] == 'assistant' %}{% generation %}"
    "{% if message['content'] is string %}{{ message['content'] }}{% else %}"
    "{% for item in message['content'] %}{% if item['type'] == 'text' %}{{ item['text'] }}{% endif %}{% endfor %}"
    "{% endif %}{{ '<|im_end|>' }}{% endgeneration %}{{ '\\n' }}"
    "{% else %}{% if message['content'] is string %}{{ message['content'] }}{% else %}"
    "{% for item in message['content'] %}{% if item['type'] == 'image' %}{{ '<image>' }}"
    "{% elif item['type'] == 'text' %}{{ item['text'] }}{% endif %}{% endfor %}{% endif %}"
    "{{ '<|im_end|>\\n' }}{% endif %}{% endfor %}"
    "{% if add_generation_prompt %}{{ '<|im_start|>assistant\\n' }}{% endif %}")


def _builtin_corpus() -> list[str]:
    words = " ".join(LABEL_WORDS.values())
    return [risk_prompt(), risk_prompt(front_view=False), risk_prompt(marks=BevMarks(True, True)), words,
            "#Scene description: The ego vehicle drives on a straight one-way road with 3 lanes. "
            "#Trajectory analysis: Over the next 3 seconds the planned trajectory slows down from 12.3 to 4.5 m/s. "
            "Its peak deceleration is 5.10 m/s². #Trajectory risk: It brakes hard. Risk: abnormal deceleration."]


def corpus_from_dataset(data_dir: str | Path | None, limit: int = 2000) -> list[str]:
    """Prompt and caption texts of a dataset folder's JSONL files (or the built-in corpus)."""
    texts = _builtin_corpus()
    if data_dir is None:
        return texts
    for path in sorted(Path(data_dir).glob("*.jsonl")):
        for _, record in iter_jsonl_records(path):
            if len(texts) >= limit:
                return texts
            for message in record.get("messages", []):
                for item in message.get("content", []):
                    if isinstance(item, dict) and item.get("type") == "text":
                        texts.append(item["text"])
    return texts


def _train_bpe_tokenizer(texts: list[str], vocab_size: int, special_tokens: list[str], folder: Path):
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import Qwen2Tokenizer

    bpe = Tokenizer(models.BPE())
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    bpe.decoder = decoders.ByteLevel()
    bpe.train_from_iterator(texts, trainers.BpeTrainer(vocab_size=vocab_size, show_progress=False,
                                                       initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    folder.mkdir(parents=True, exist_ok=True)
    bpe.model.save(str(folder))
    tokenizer = Qwen2Tokenizer(vocab=str(folder / "vocab.json"), merges=str(folder / "merges.txt"))
    (folder / "vocab.json").unlink()
    (folder / "merges.txt").unlink()
    tokenizer.add_special_tokens({"additional_special_tokens": special_tokens})
    # eos / pad only after the special tokens exist, or their ids shift.
    tokenizer.eos_token = "<|im_end|>"
    tokenizer.pad_token = "<|endoftext|>"
    return tokenizer


def _finish(model, tokenizer, processor, out_dir: Path) -> Path:
    eos, pad = tokenizer.convert_tokens_to_ids("<|im_end|>"), tokenizer.convert_tokens_to_ids("<|endoftext|>")
    for config in (model.config, getattr(model.config, "text_config", None)):
        if config is not None:
            config.bos_token_id, config.eos_token_id, config.pad_token_id = None, eos, pad
    model.generation_config.bos_token_id = None
    model.generation_config.eos_token_id = eos
    model.generation_config.pad_token_id = pad
    model.save_pretrained(out_dir)
    processor.save_pretrained(out_dir)
    return out_dir


DIMENSIONS = ("tiny", "tiny_wide", "qwen2_5_vl_7b")
# (decoder hidden, decoder MLP, vision hidden, vision MLP) of the toy sizes. tiny_wide: the 807k-weight model that
# bench learnability builds (0.426 and 0.420 accuracy in 30 CPU minutes against 0.386 and 0.384 for tiny; the lab notes).
TOY_WIDTHS = {"tiny": (64, 128, 32, 64), "tiny_wide": (128, 256, 64, 128)}


def build_tiny_qwen2_5_vl(out_dir: Path, texts: list[str], *, seed: int, vocab_size: int = 1024,
                          max_pixels: int = TINY_QWEN_MAX_PIXELS, dims: str = "tiny") -> Path:
    import torch
    from transformers import Qwen2_5_VLConfig, Qwen2_5_VLForConditionalGeneration, Qwen2VLImageProcessorPil

    from drivemrp.vlm.processors import image_only_qwen_processor_class, register_processors

    register_processors()
    tokenizer = _train_bpe_tokenizer(texts, vocab_size, QWEN_SPECIAL_TOKENS, out_dir / ".bpe")
    import trl

    template = (importlib.resources.files(trl) / "chat_templates" / "qwen2_5_vl.jinja").read_text(encoding="utf-8")
    tokenizer.chat_template = template
    ids = {name: tokenizer.convert_tokens_to_ids(token) for name, token in
           (("image_token_id", "<|image_pad|>"), ("video_token_id", "<|video_pad|>"),
            ("vision_start_token_id", "<|vision_start|>"), ("vision_end_token_id", "<|vision_end|>"))}
    text_hidden, text_mlp, vision_hidden, vision_mlp = TOY_WIDTHS.get(dims, TOY_WIDTHS["tiny"])
    head_dim = text_hidden // 4
    if dims == "qwen2_5_vl_7b":
        # Qwen2.5-VL-7B's published dimensions with random weights (GPU checks: scripts/gpu_check.sh); the small
        # vocabulary's ids all lie inside the 152,064-row embedding.
        from drivemrp.vlm.full_size_bench import QWEN2_5_VL_7B_TEXT, QWEN2_5_VL_7B_VISION

        config = Qwen2_5_VLConfig(text_config=QWEN2_5_VL_7B_TEXT, vision_config=QWEN2_5_VL_7B_VISION, **ids)
    else:
        config = Qwen2_5_VLConfig(
            text_config={"vocab_size": len(tokenizer), "hidden_size": text_hidden, "intermediate_size": text_mlp,
                         "num_hidden_layers": 2, "num_attention_heads": 4, "num_key_value_heads": 2,
                         "max_position_embeddings": 8192, "initializer_range": 0.1,
                         # The small vocabulary's own ids: Qwen's defaults (151643 / 151645) lie outside it.
                         # (pad stays unset here: a padding_idx would zero its embedding row at init.)
                         "bos_token_id": None, "eos_token_id": tokenizer.convert_tokens_to_ids("<|im_end|>"),
                         # M-RoPE: temporal, height, width sections summing to head_dim / 2.
                         "rope_parameters": {"rope_type": "default", "rope_theta": 10000.0,
                                             "mrope_section": [2, 3, head_dim // 2 - 5]}},
            vision_config={"depth": 2, "hidden_size": vision_hidden, "intermediate_size": vision_mlp, "num_heads": 2,
                           "out_hidden_size": text_hidden, "fullatt_block_indexes": [1], "window_size": 112,
                           "patch_size": 14,
                           "spatial_merge_size": 2, "temporal_patch_size": 2, "initializer_range": 0.1},
            **ids)
    torch.manual_seed(seed)
    if dims in TOY_WIDTHS:
        model = Qwen2_5_VLForConditionalGeneration(config)
    else:
        # 8.3 B weights: made in bf16, on the GPU where there is one (fp32 on the CPU would need 33 GB).
        default_dtype = torch.get_default_dtype()
        torch.set_default_dtype(torch.bfloat16)
        try:
            with torch.device("cuda" if torch.cuda.is_available() else "cpu"):
                model = Qwen2_5_VLForConditionalGeneration(config)
        finally:
            torch.set_default_dtype(default_dtype)
    image_processor = Qwen2VLImageProcessorPil(min_pixels=min(TINY_QWEN_MIN_PIXELS, max_pixels), max_pixels=max_pixels)
    processor = image_only_qwen_processor_class()(image_processor=image_processor, tokenizer=tokenizer,
                                                  chat_template=template)
    return _finish(model, tokenizer, processor, out_dir)


def build_tiny_llava(out_dir: Path, texts: list[str], *, seed: int, vocab_size: int = 1024) -> Path:
    import torch
    from transformers import (CLIPImageProcessorPil, CLIPVisionConfig, LlamaConfig, LlavaConfig,
                              LlavaForConditionalGeneration, LlavaProcessor)

    tokenizer = _train_bpe_tokenizer(texts, vocab_size, ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<image>"],
                                     out_dir / ".bpe")
    tokenizer.chat_template = LLAVA_CHAT_TEMPLATE
    vision = CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                              image_size=112, patch_size=14, projection_dim=32, initializer_range=0.1)
    text = LlamaConfig(vocab_size=len(tokenizer), hidden_size=64, intermediate_size=128, num_hidden_layers=2,
                       num_attention_heads=4, num_key_value_heads=2, max_position_embeddings=8192,
                       initializer_range=0.1)
    config = LlavaConfig(vision_config=vision, text_config=text,
                         image_token_id=tokenizer.convert_tokens_to_ids("<image>"),
                         vision_feature_select_strategy="default", vision_feature_layer=-1)
    torch.manual_seed(seed)
    model = LlavaForConditionalGeneration(config)
    image_processor = CLIPImageProcessorPil(size={"shortest_edge": 112}, crop_size={"height": 112, "width": 112})
    processor = LlavaProcessor(image_processor=image_processor, tokenizer=tokenizer, patch_size=14,
                               vision_feature_select_strategy="default", chat_template=LLAVA_CHAT_TEMPLATE,
                               num_additional_image_tokens=1)
    return _finish(model, tokenizer, processor, out_dir)


def build_tiny_model(arch: str, out_dir: str | Path, *, data_dir: str | Path | None = None, seed: int = 0,
                     max_pixels: int | None = None, dims: str = "tiny") -> Path:
    """Build and save a tiny model + processor of ``arch`` into ``out_dir`` (``max_pixels``, ``dims``: Qwen
    only; ``dims="qwen2_5_vl_7b"``: random weights at the 7B model's dimensions, about 16 GiB in bf16)."""
    if dims not in DIMENSIONS:
        raise DriveMRPError(f"--dims {dims!r}: expected one of {', '.join(DIMENSIONS)}")
    if dims != "tiny" and arch != "qwen2_5_vl":
        raise DriveMRPError(f"--dims {dims} with --arch {arch}: only qwen2_5_vl has other dimensions here")
    if arch not in ARCHITECTURES:
        raise DriveMRPError(f"--arch {arch!r}: expected one of {', '.join(ARCHITECTURES)}")
    if max_pixels is not None and arch != "qwen2_5_vl":
        raise DriveMRPError(f"--max-pixels with --arch {arch}: its CLIP vision tower takes a fixed 112 x 112 px")
    if max_pixels is not None and max_pixels < 28 * 28:
        raise DriveMRPError(f"--max-pixels {max_pixels}: expected at least 784 (one 28 x 28 px visual token)")
    out_dir = Path(out_dir)
    if data_dir is not None and not any(Path(data_dir).glob("*.jsonl")):
        raise DriveMRPError(f"{data_dir}: no split files (*.jsonl) to train the vocabulary on; make the dataset "
                            f"with 'drivemrp synth' or leave out --data for the built-in corpus")
    ensure_writable_dir(out_dir, "model folder")
    texts = corpus_from_dataset(data_dir)
    if arch == "qwen2_5_vl":
        path = build_tiny_qwen2_5_vl(out_dir, texts, seed=seed, max_pixels=max_pixels or TINY_QWEN_MAX_PIXELS,
                                     dims=dims)
    else:
        path = build_tiny_llava(out_dir, texts, seed=seed)
    import shutil

    shutil.rmtree(out_dir / ".bpe", ignore_errors=True)
    return path
