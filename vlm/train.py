"""SFT of a VLM on the dataset with TRL's ``SFTTrainer`` and a PEFT LoRA (or GRPO against the rules,
``method: grpo``: :mod:`drivemrp.vlm.grpo_train`); runs under ``accelerate launch``.

    drivemrp train --config configs/train/tiny_cpu.yaml
    accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train \\
        --config configs/train/qwen2_5_vl_7b_lora.yaml

Loss on the assistant answer only (``assistant_only_loss`` with the chat
template's generation markers; a template without them is refused rather
than silently training on the prompt and the image tokens). The vision tower
is frozen under ``mode: lora`` (LoRA targets match the language model only), trained
fully under ``lora_vision``; ``full`` trains every weight (:mod:`drivemrp.vlm.training_modes`).
The processor with the run's image pixel budget is saved beside the adapter (or
the full model), so prediction sees images as training did. Eval loss on the val
split, checkpoints every ``save_steps`` with resume, TensorBoard logs.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

from drivemrp.atomic_io import ensure_writable_dir, remove_if_empty
from drivemrp.config import config_to_dict, load_config
from drivemrp.dataset_format import split_index_path
from drivemrp.errors import DriveMRPError
from drivemrp.vlm.inputs import load_split_dataset
from drivemrp.vlm.processors import image_token_id, load_model, load_processor, set_image_pixels, tokens_per_image
from drivemrp.vlm.train_config import TrainConfig
from drivemrp.vlm.training_modes import parameter_counts, peft_config_for

log = logging.getLogger(__name__)


def _has_generation_markers(processor) -> bool:
    template = getattr(processor, "chat_template", None) or getattr(processor.tokenizer, "chat_template", "") or ""
    if "{% generation %}" in template or "{%- generation %}" in template:
        return True
    # TRL swaps in its training copy (with markers) for the official templates it ships.
    import importlib.resources

    import trl

    folder = importlib.resources.files(trl) / "chat_templates"
    return any(template == (folder / name).read_text(encoding="utf-8")
               for name in ("qwen2_5_vl.jinja", "qwen3_vl.jinja", "idefics3.jinja", "smolvlm.jinja",
                            "llava_next.jinja")
               if (folder / name.replace(".jinja", "_training.jinja")).is_file())


def last_checkpoint(output_dir: Path) -> str | None:
    checkpoints = sorted(output_dir.glob("checkpoint-*"), key=lambda p: int(p.name.split("-")[-1])
                         if p.name.split("-")[-1].isdigit() else -1)
    return str(checkpoints[-1]) if checkpoints else None


def build_trainer(config: TrainConfig, *, use_cpu: bool | None = None, callbacks=None):
    """The ``SFTTrainer`` for ``config`` (model, processor, data, LoRA), not yet trained."""
    import torch
    from trl import SFTConfig, SFTTrainer

    processor = load_processor(config.model)
    set_image_pixels(processor, min_pixels=config.image_min_pixels, max_pixels=config.image_max_pixels,
                     where=f"{config.model}: image_min_pixels / image_max_pixels")
    if not _has_generation_markers(processor):
        raise DriveMRPError(f"{config.model}: the chat template has no {{% generation %}} markers, so the loss "
                            f"cannot be limited to the answer; add them (see TRL's *_training.jinja templates)")
    model, notes = load_model(config.model, dtype=config.dtype, attention=config.attention)
    train = load_split_dataset(config.data, config.train_split, config.inputs,
                               max_samples=config.max_train_samples or None,
                               risk_only_share=config.risk_only_answer_share,
                               sentence_dropout=config.sentence_dropout, seed=config.seed)
    evaluation = None
    if config.eval_split:
        path = split_index_path(config.data, config.eval_split)
        if path.is_file() and path.stat().st_size:
            evaluation = load_split_dataset(config.data, config.eval_split, config.inputs,
                                            max_samples=config.max_eval_samples or None)
        else:
            log.warning("%s is empty or missing: training without evaluation", path)
    cpu = (not torch.cuda.is_available()) if use_cpu is None else use_cpu
    optim = config.optim
    args = SFTConfig(
        output_dir=config.output_dir, seed=config.seed, use_cpu=cpu,
        learning_rate=optim.learning_rate, lr_scheduler_type=optim.scheduler,
        warmup_steps=optim.warmup_ratio,  # a float below 1 is a ratio of the total steps
        weight_decay=optim.weight_decay, num_train_epochs=optim.epochs, max_steps=optim.max_steps,
        per_device_train_batch_size=optim.batch_size, per_device_eval_batch_size=optim.batch_size,
        gradient_accumulation_steps=optim.gradient_accumulation, max_grad_norm=optim.max_grad_norm,
        optim="adamw_torch", bf16=model.dtype == torch.bfloat16, fp16=model.dtype == torch.float16,
        activation_checkpointing=config.gradient_checkpointing,
        eval_strategy="steps" if evaluation is not None else "no", eval_steps=config.eval_steps,
        save_strategy="steps", save_steps=config.save_steps, save_total_limit=config.save_total_limit,
        logging_steps=config.logging_steps, report_to=[] if config.report_to == "none" else [config.report_to],
        assistant_only_loss=True, max_length=None, dataloader_num_workers=config.dataloader_workers,
        remove_unused_columns=False, disable_tqdm=False)
    try:
        lora = peft_config_for(config.mode, config.lora, model)
    except ValueError as exc:
        raise DriveMRPError(f"mode: {exc}") from None
    loss_func = None
    if config.risk_loss_weight != 1.0:
        from drivemrp.vlm.risk_weighted_loss import risk_header_ids, risk_weighted_loss

        loss_func = risk_weighted_loss(risk_header_ids(processor.tokenizer), config.risk_loss_weight)
    trainer_class = SFTTrainer
    label_losses = config.vision_label_loss_weight > 0 or config.decoder_label_loss_weight > 0
    if label_losses:
        from drivemrp.vlm.label_loss_trainer import LabelLossSFTTrainer

        trainer_class = LabelLossSFTTrainer
    trainer = trainer_class(model=model, args=args, train_dataset=train, eval_dataset=evaluation,
                            processing_class=processor, peft_config=lora, callbacks=callbacks,
                            compute_loss_func=loss_func)
    if label_losses:
        try:
            trainer.setup_label_losses(vision_weight=config.vision_label_loss_weight,
                                       decoder_weight=config.decoder_label_loss_weight,
                                       image_token_id=image_token_id(processor), seed=config.seed)
        except ValueError as exc:
            raise DriveMRPError(f"vision_label_loss_weight / decoder_label_loss_weight: {exc}") from None
    trainer.drivemrp_notes = notes
    trainer.drivemrp_tokens_per_image = _tokens_per_image(processor, train)
    return trainer


def _tokens_per_image(processor, train) -> dict[str, int]:
    """Tokens each image of the first training sample becomes (by its file name: bev.png, front_view.png)."""
    from pathlib import PurePath

    out = {}
    for image in train[0]["images"]:
        name = PurePath(getattr(image, "filename", "") or f"image{len(out)}").name
        out[name] = tokens_per_image(processor, *image.size)
    return out


def train(config: TrainConfig, *, use_cpu: bool | None = None, callbacks=None) -> dict:
    """Train, save the adapter and the processor in ``output_dir``; returns the summary written there."""
    output_dir = Path(config.output_dir)
    created = ensure_writable_dir(output_dir, "training output folder")
    try:
        if config.method == "grpo":
            from drivemrp.vlm.grpo_train import build_grpo_trainer

            trainer = build_grpo_trainer(config, use_cpu=use_cpu, callbacks=callbacks)
        else:
            trainer = build_trainer(config, use_cpu=use_cpu, callbacks=callbacks)
    except BaseException:
        if created:
            remove_if_empty(output_dir)  # an early error leaves no empty folder behind
        raise
    resume = last_checkpoint(output_dir) if config.resume else None
    import torch

    if torch.cuda.is_available():
        torch.cuda.reset_peak_memory_stats()
    result = trainer.train(resume_from_checkpoint=resume)
    # What predict takes: the base model and the adapter, or (mode full) the trained model alone. A GRPO LoRA
    # trained on top of a merged SFT adapter fits only that merge, so it is merged too and saved as a whole model.
    merged = config.method == "grpo" and bool(config.grpo.sft_adapter) and config.mode != "full"
    whole = config.mode == "full" or merged
    saved = output_dir / ("model" if whole else "adapter")
    if merged:
        if trainer.is_world_process_zero():
            trainer.accelerator.unwrap_model(trainer.model).merge_and_unload().save_pretrained(str(saved))
    else:
        trainer.save_model(str(saved))
    summary = {"model": config.model, "method": config.method, "mode": config.mode,
               "adapter": None if whole else str(saved),
               "predict_model": str(saved) if whole else config.model,
               "resumed_from": resume, "train_loss": result.training_loss, "global_step": trainer.state.global_step,
               "parameters": parameter_counts(trainer.model), "tokens_per_image": trainer.drivemrp_tokens_per_image,
               "speed": _speed(trainer, result),
               "log_history": trainer.state.log_history, "fallbacks": trainer.drivemrp_notes,
               "config": config_to_dict(config)}
    if config.method == "grpo":
        from drivemrp.vlm.grpo_train import reward_curve

        summary["reward_curve"] = reward_curve(trainer.state.log_history)
    if trainer.is_world_process_zero():
        trainer.processing_class.save_pretrained(str(saved))
        (output_dir / "train_summary.json").write_text(json.dumps(summary, indent=2, default=str), encoding="utf-8")
    return summary


def _speed(trainer, result) -> dict:
    """Training tokens/s (per process: what each GPU did) from TRL's token count, and the peak GPU memory."""
    import torch

    runtime = result.metrics.get("train_runtime") or 0.0
    tokens = max((h.get("num_tokens", 0) for h in trainer.state.log_history), default=0)
    world = max(1, trainer.args.world_size)
    out = {"train_runtime_s": round(runtime, 1),
           "tokens_per_s_per_process": round(tokens / world / runtime, 1) if runtime and tokens else None}
    if torch.cuda.is_available():
        out["peak_gpu_memory_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
    return out


def outcome_line(summary: dict) -> str:
    """One line on what a run left and how to predict with it."""
    if summary["adapter"] is None:
        where = f"trained model: {summary['predict_model']} (predict --model {summary['predict_model']})"
    else:
        where = (f"adapter: {summary['adapter']} (predict --model {summary['predict_model']} --adapter "
                 f"{summary['adapter']})")
    tokens = ", ".join(f"{name} {count}" for name, count in summary.get("tokens_per_image", {}).items())
    return (f"{where}; train loss {summary['train_loss']:.4f} after {summary['global_step']} steps; mode "
            f"{summary['mode']}, {summary['parameters']['trainable']:,} trainable parameters"
            + (f"; tokens per image: {tokens}" if tokens else "")
            + (f"; fallbacks: {'; '.join(summary['fallbacks'])}" if summary["fallbacks"] else ""))


def load_train_config(path: str | None, overrides: list[str]) -> TrainConfig:
    return load_config(TrainConfig, path, overrides)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drivemrp.vlm.train",
                                     description="SFT + LoRA of a VLM on a DriveMRP dataset (accelerate-ready).")
    parser.add_argument("--config", type=Path, default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        config = load_train_config(args.config, args.overrides)
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world > 1:
            import torch

            torch.set_num_threads(max(1, (os.cpu_count() or 1) // world))
        summary = train(config)
    except DriveMRPError as exc:
        print(f"drivemrp: error: {exc}", file=sys.stderr)
        return 2
    print(outcome_line(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
