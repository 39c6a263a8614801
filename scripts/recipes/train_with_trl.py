"""Fine-tune a vision-language model on a DriveMRP dataset with plain TRL + PEFT, without drivemrp.

What a user who already runs TRL needs: the dataset's ``{split}.jsonl`` are TRL's conversational vision
format (``messages`` with one ``{"type": "image"}`` per image, then the prompt; the assistant's caption) and
``images`` paths relative to the dataset folder. Join them to the folder, cast them to images, train with the
loss on the answer only (``assistant_only_loss``, TRL >= 1.x; the chat template needs ``{% generation %}``
markers, which TRL adds itself to the official Qwen2.5-VL / LLaVA-Next templates it ships).

    python scripts/recipes/train_with_trl.py --data runs/dataset --model Qwen/Qwen2.5-VL-7B-Instruct \
        --out runs/trl-lora --max-steps 1000

A Qwen2.5-VL processor needs torchvision (as for any Qwen2.5-VL checkpoint in stock transformers).
"""

from __future__ import annotations

import argparse
import os


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="a dataset folder made by 'drivemrp synth'")
    parser.add_argument("--model", required=True, help="a model folder or hub id (AutoModelForImageTextToText)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--split", default="train")
    parser.add_argument("--max-steps", type=int, default=1000)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--learning-rate", type=float, default=1e-4)
    parser.add_argument("--lora-rank", type=int, default=16)
    parser.add_argument("--cpu", action="store_true")
    args = parser.parse_args()

    import datasets
    from peft import LoraConfig
    from transformers import AutoModelForImageTextToText, AutoProcessor
    from trl import SFTConfig, SFTTrainer

    data = datasets.load_dataset("json", data_files=os.path.join(args.data, f"{args.split}.jsonl"), split="train")
    # Image paths in the split files are relative to the dataset folder.
    data = data.map(lambda row: {"images": [os.path.join(args.data, path) for path in row["images"]]})
    data = data.cast_column("images", datasets.Sequence(datasets.Image()))
    data = data.select_columns(["images", "messages"])

    processor = AutoProcessor.from_pretrained(args.model)
    model = AutoModelForImageTextToText.from_pretrained(args.model)
    # LoRA on the language model only (the vision tower has gate/up/down projections too).
    lora = LoraConfig(r=args.lora_rank, lora_alpha=2 * args.lora_rank, lora_dropout=0.05,
                      target_modules=r".*language_model.*\.(q_proj|k_proj|v_proj|o_proj|gate_proj|up_proj|down_proj)")
    config = SFTConfig(output_dir=args.out, max_steps=args.max_steps, per_device_train_batch_size=args.batch_size,
                       learning_rate=args.learning_rate, assistant_only_loss=True, max_length=None,
                       remove_unused_columns=False, use_cpu=args.cpu, report_to=[], logging_steps=1,
                       save_strategy="no")
    trainer = SFTTrainer(model=model, args=config, train_dataset=data, processing_class=processor, peft_config=lora)
    trainer.train()
    trainer.save_model(args.out)
    processor.save_pretrained(args.out)


if __name__ == "__main__":
    main()
