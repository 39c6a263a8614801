"""The training config the vlm tests share (the dataset and tiny models are in tests/conftest.py: the
experiments use them too)."""

from __future__ import annotations


def tiny_train_config(model, data, out, *extra):
    from drivemrp.config import load_config
    from drivemrp.vlm.train_config import TrainConfig

    return load_config(TrainConfig, None, [
        f"model={model}", f"data={data}", f"output_dir={out}", "dtype=fp32", "report_to=none",
        "optim.learning_rate=0.01", "optim.warmup_ratio=0.0", "optim.batch_size=2", "optim.max_steps=20",
        "lora.dropout=0.0", "logging_steps=5", "save_steps=10", "eval_steps=10", "max_eval_samples=4", *extra])
