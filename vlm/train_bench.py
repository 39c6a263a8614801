"""``drivemrp bench train``: SFT + LoRA training throughput of the tiny Qwen2.5-VL on this machine.

For each batch size: samples/s and supervised tokens/s over timed steps
(the first steps, with their one-off costs, are left out), and the process's
peak memory so far. The baseline in the same run is batch size 1; the ratio
of each batch size to it is printed. Inputs are the dataset's shapes: a
448 x 448 BEV and a 640 x 360 front view per sample, our prompt and a
caption of typical length.
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time

import numpy as np

from drivemrp.machine import describe_machine, print_bench_report

_CAPTION = ("#Scene description: The ego vehicle drives on a straight one-way road with 3 lanes in the ego's "
            "direction. Within 50 m there are 6 vehicles and one pedestrian. The ego follows vehicle 10, 26 m ahead "
            "at 5.8 m/s. Its current speed is 7.6 m/s.\n#Trajectory analysis: The plan slows down from 7.6 m/s to "
            "0.0 m/s within 3 seconds. It brakes at up to 6.65 m/s². It stays in its lane.\n#Trajectory risk: The "
            "deceleration peaks at 6.65 m/s² and stays severe for 1.1 s. The risk is abnormal deceleration.\n")


def _peak_rss_gib() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 ** 3 if sys.platform == "darwin" else 1024 ** 2)


def _dataset(num: int, folder: str):
    import datasets
    from PIL import Image

    from drivemrp.prompts import risk_prompt

    rng = np.random.default_rng(0)
    paths = []
    for k in range(4):
        bev = Image.fromarray(rng.integers(0, 255, (448, 448, 3), dtype=np.uint8))
        front = Image.fromarray(rng.integers(0, 255, (360, 640, 3), dtype=np.uint8))
        bev.save(f"{folder}/bev{k}.png")
        front.save(f"{folder}/front{k}.png")
        paths.append([f"{folder}/bev{k}.png", f"{folder}/front{k}.png"])
    rows = [{"images": paths[i % 4],
             "messages": [{"role": "user", "content": [{"type": "image"}, {"type": "image"},
                                                        {"type": "text", "text": risk_prompt()}]},
                          {"role": "assistant", "content": [{"type": "text", "text": _CAPTION}]}]}
            for i in range(num)]
    return datasets.Dataset.from_list(rows).cast_column("images", datasets.Sequence(datasets.Image()))


def run_train_bench(*, batch_sizes: list[int], steps: int, as_json: bool) -> int:
    import torch
    from peft import LoraConfig
    from transformers import TrainerCallback
    from trl import SFTConfig, SFTTrainer

    from drivemrp.vlm.processors import load_model, load_processor
    from drivemrp.vlm.tiny_models import build_tiny_model
    from drivemrp.vlm.train_config import LANGUAGE_MODEL_LINEARS

    warmup = 2

    class StepClock(TrainerCallback):
        def __init__(self):
            self.times = []

        def on_step_end(self, args, state, control, **kwargs):
            self.times.append(time.perf_counter())

    figures = []
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-train-") as folder:
        model_dir = build_tiny_model("qwen2_5_vl", f"{folder}/model", seed=0)
        for batch_size in batch_sizes:
            processor = load_processor(str(model_dir))
            model, _ = load_model(str(model_dir))
            data = _dataset(batch_size * (steps + warmup), folder)
            clock = StepClock()
            args = SFTConfig(output_dir=f"{folder}/out-{batch_size}", max_steps=steps + warmup,
                             per_device_train_batch_size=batch_size, learning_rate=1e-3, report_to=[],
                             save_strategy="no", logging_steps=1, assistant_only_loss=True, max_length=None,
                             use_cpu=not torch.cuda.is_available(), disable_tqdm=True, remove_unused_columns=False)
            trainer = SFTTrainer(model=model, args=args, train_dataset=data, processing_class=processor,
                                 peft_config=LoraConfig(r=16, lora_alpha=32, target_modules=LANGUAGE_MODEL_LINEARS,
                                                        task_type="CAUSAL_LM"), callbacks=[clock])
            trainer.train()
            seconds = clock.times[-1] - clock.times[warmup - 1]
            tokens = [h["num_tokens"] for h in trainer.state.log_history if "num_tokens" in h]
            timed_tokens = tokens[-1] - tokens[warmup - 1]
            figures.append({"batch_size": batch_size, "samples_per_s": round(batch_size * steps / seconds, 2),
                            "tokens_per_s": round(timed_tokens / seconds, 1),
                            "seconds_per_step": round(seconds / steps, 4),
                            "peak_memory_gib": round(_peak_rss_gib(), 2)})
    base = figures[0]["samples_per_s"]
    for row in figures:
        row["ratio_to_batch_size_1"] = round(row["samples_per_s"] / base, 2) if base else None
    result = {"benchmark": "train", "machine": describe_machine(), "model": "tiny qwen2_5_vl (random, 1k vocab)",
              "device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu",
              "torch": torch.__version__, "threads": torch.get_num_threads(), "steps": steps, "per_batch_size": figures}
    lines = [f"{'batch':>6}{'samples/s':>12}{'tokens/s':>12}{'s/step':>10}{'peak GiB':>10}{'vs batch 1':>12}"]
    lines += [f"{r['batch_size']:>6}{r['samples_per_s']:>12}{r['tokens_per_s']:>12}{r['seconds_per_step']:>10}"
              f"{r['peak_memory_gib']:>10}{r['ratio_to_batch_size_1']:>11}x" for r in figures]
    lines.append("tokens/s counts every input token of a step (prompt, image tokens, answer); the loss is on the "
                 "answer only")
    return print_bench_report(result, lines, as_json=as_json, note=f"; torch {torch.__version__} on {result['device']}")
