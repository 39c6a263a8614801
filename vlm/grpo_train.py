"""GRPO of a VLM against the rules (``method: grpo``): TRL's ``GRPOTrainer``, accelerate-ready like SFT.

Each training prompt is the sample's pictures and prompt; ``grpo.num_generations`` answers are sampled for it
and each is rewarded from the sample's record (:mod:`drivemrp.vlm.grpo_rewards`: the label, fact precision,
fact recall, the format), so the model is pushed towards answers whose numbers are true, not only fluent.
It starts from an SFT model: ``model`` is a trained model folder (mode ``full``), or the base model with the SFT
LoRA in ``grpo.sft_adapter`` (merged first); ``mode`` says what GRPO trains, as for SFT (a new LoRA, or every
weight). The model lands where SFT puts it (``OUTPUT_DIR/model`` or ``OUTPUT_DIR/adapter``), with its processor.
"""

from __future__ import annotations

import json
import logging

from drivemrp.dataset_format import TRAJECTORY_FILE, sample_folder
from drivemrp.errors import DriveMRPError
from drivemrp.vlm.grpo_rewards import reward_functions
from drivemrp.vlm.inputs import read_split_rows
from drivemrp.vlm.processors import has_processor_files, load_model, load_processor, set_image_pixels
from drivemrp.vlm.train_config import TrainConfig
from drivemrp.vlm.training_modes import peft_config_for

log = logging.getLogger(__name__)


def grpo_rows(config: TrainConfig) -> list[dict]:
    """Prompt rows for GRPO: ``prompt`` (the user turn, one image placeholder per picture), ``images``,
    ``label``, ``reference`` (the caption) and ``record`` (``trajectory.json`` as a JSON string: what the
    rewards check against)."""
    rows = read_split_rows(config.data, config.train_split, config.inputs, with_answer=True,
                           max_samples=config.max_train_samples or None)
    out = []
    for row in rows:
        folder = sample_folder(config.data, config.train_split, row["id"], where=f"{config.data} {row['id']}")
        try:
            record = (folder / TRAJECTORY_FILE).read_text(encoding="utf-8")
            json.loads(record)
        except (OSError, ValueError) as exc:
            raise DriveMRPError(f"{folder / TRAJECTORY_FILE}: unreadable ({exc}); GRPO rewards need it") from None
        out.append({"id": row["id"], "label": row["label"], "images": row["images"], "prompt": row["messages"][:1],
                    "reference": row["messages"][1]["content"][0]["text"], "record": record})
    if not out:
        raise DriveMRPError(f"{config.data}: split {config.train_split!r} is empty")
    return out


def _starting_model(config: TrainConfig):
    """The SFT model GRPO starts from (an SFT adapter merged in) and the folder its processor comes from."""
    model, notes = load_model(config.model, dtype=config.dtype, attention=config.attention)
    processor_from = config.model
    if config.grpo.sft_adapter:
        from drivemrp.vlm.predict import attach_adapter

        model = attach_adapter(model, config.grpo.sft_adapter).merge_and_unload()
        if has_processor_files(config.grpo.sft_adapter):
            processor_from = config.grpo.sft_adapter
        notes = [*notes, f"started from {config.model} with the SFT adapter {config.grpo.sft_adapter} merged"]
    return model, processor_from, notes


def build_grpo_trainer(config: TrainConfig, *, use_cpu: bool | None = None, callbacks=None):
    """The ``GRPOTrainer`` for ``config`` (the SFT model, its processor, prompt rows, rewards), not yet trained."""
    import datasets
    import torch
    from trl import GRPOConfig, GRPOTrainer

    model, processor_from, notes = _starting_model(config)
    processor = load_processor(processor_from, padding_side="left")  # generation pads on the left
    set_image_pixels(processor, min_pixels=config.image_min_pixels, max_pixels=config.image_max_pixels,
                     where=f"{config.model}: image_min_pixels / image_max_pixels")
    train = datasets.Dataset.from_list(grpo_rows(config)).cast_column("images", datasets.Sequence(datasets.Image()))
    functions, weights = reward_functions(config.grpo.weights())
    optim, grpo = config.optim, config.grpo
    cpu = (not torch.cuda.is_available()) if use_cpu is None else use_cpu
    # Every prompt's answers are compared with each other: a step's prompts times answers must split into whole
    # groups, so the batch counts answers (prompts x num_generations).
    args = GRPOConfig(
        output_dir=config.output_dir, seed=config.seed, use_cpu=cpu,
        learning_rate=optim.learning_rate, lr_scheduler_type=optim.scheduler, warmup_steps=optim.warmup_ratio,
        weight_decay=optim.weight_decay, num_train_epochs=optim.epochs, max_steps=optim.max_steps,
        per_device_train_batch_size=optim.batch_size * grpo.num_generations,
        gradient_accumulation_steps=optim.gradient_accumulation, max_grad_norm=optim.max_grad_norm,
        num_generations=grpo.num_generations, max_completion_length=grpo.max_completion_length,
        temperature=grpo.temperature, beta=grpo.beta, reward_weights=weights,
        bf16=model.dtype == torch.bfloat16, fp16=model.dtype == torch.float16,
        activation_checkpointing=config.gradient_checkpointing,
        save_strategy="steps", save_steps=config.save_steps, save_total_limit=config.save_total_limit,
        logging_steps=config.logging_steps, report_to=[] if config.report_to == "none" else [config.report_to],
        dataloader_num_workers=config.dataloader_workers, remove_unused_columns=False, disable_tqdm=False)
    try:
        lora = peft_config_for(config.mode, config.lora, model)
    except ValueError as exc:
        raise DriveMRPError(f"mode: {exc}") from None
    trainer = GRPOTrainer(model=model, reward_funcs=functions, args=args, train_dataset=train,
                          processing_class=processor, peft_config=lora, callbacks=callbacks)
    trainer.drivemrp_notes = notes
    trainer.drivemrp_tokens_per_image = {}
    return trainer


def reward_curve(log_history: list[dict]) -> list[dict]:
    """Per logged GRPO step: the step, the weighted reward and each reward's mean (``rewards/<name>/mean``)."""
    curve = []
    for entry in log_history:
        if "reward" not in entry:
            continue
        point = {"step": entry.get("step"), "reward": entry["reward"]}
        for key, value in entry.items():
            if key.startswith("rewards/") and key.endswith("/mean"):
                point[key.split("/")[1].removesuffix("_reward")] = value
        curve.append(point)
    return curve
