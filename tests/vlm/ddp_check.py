"""Run under torchrun with 2 CPU processes: train a few steps, write each rank's LoRA digest and first batch."""

import hashlib
import json
import os
import sys

import torch

from drivemrp.vlm.train import build_trainer
from tests.vlm.conftest import tiny_train_config


def lora_digest(model) -> str:
    digest = hashlib.sha256()
    for name, parameter in sorted(model.named_parameters()):
        if "lora_" in name:
            digest.update(parameter.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


def main() -> None:
    model, data, out = sys.argv[1:4]
    torch.set_num_threads(1)
    config = tiny_train_config(model, data, out, "optim.max_steps=3", "eval_split=", "save_steps=100")
    trainer = build_trainer(config, use_cpu=True)
    first_batch = next(iter(trainer.get_train_dataloader()))["input_ids"]
    before = lora_digest(trainer.model)
    trainer.train()
    rank = int(os.environ["RANK"])
    record = {"rank": rank, "world_size": trainer.args.world_size, "before": before,
              "after": lora_digest(trainer.model),
              "first_batch": hashlib.sha256(first_batch.numpy().tobytes()).hexdigest()}
    with open(os.path.join(out, f"rank-{rank}.json"), "w", encoding="utf-8") as handle:
        json.dump(record, handle)


if __name__ == "__main__":
    main()
