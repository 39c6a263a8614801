"""The GPU check's steps, run by scripts/gpu_check.sh on the lent machine's own Python with the carried wheels
(scripts/gpu_wheels.sh) on PYTHONPATH. Each step is a ``python -m drivemrp`` command in its own process (so one
step's GPU memory is freed before the next), its output kept in OUT/logs/STEP.log. A failed bench is reported and
the run goes on; any other failed step, or the deadline, ends the check, and what was measured until then is still
written. The last line printed is one JSON object, also written to OUT/gpu_check.json.

Steps: the environment (versions, the GPU torch and JAX see); ``bench sim`` (the JAX kernel on the GPU, and on the
host CPU for the ratio); ``bench train --full-size`` (Qwen2.5-VL-7B dimensions, bf16, LoRA r 64); a 64-sample
dataset; random weights at the 7B dimensions; ``drivemrp train`` with the paper's config for 10 steps (no
gradient accumulation: the speed per step is the figure, not the optimisation); ``drivemrp predict`` on 8 samples
with the adapter. ``--dry-run``: the same steps on the CPU at tiny dimensions.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ENVIRONMENT_PROBE = r"""
import importlib.metadata as md, json, sys
import torch, jax
names = ["torch", "transformers", "trl", "peft", "accelerate", "datasets", "jax", "jaxlib", "numpy", "drivemrp"]
import drivemrp
print(json.dumps({
    "python": sys.version.split()[0], "prefix": sys.prefix, "drivemrp_from": drivemrp.__file__,
    "versions": {name: md.version(name) for name in names},
    "torch_cuda": torch.cuda.is_available(),
    "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    "gpus": torch.cuda.device_count(),
    "jax_backend": jax.default_backend(), "jax_devices": [str(d.device_kind) for d in jax.devices()],
}))
"""


class StepFailed(Exception):
    pass


class Check:
    """Runs the steps in order against one overall deadline and keeps their figures."""

    def __init__(self, out: Path, deadline_s: float):
        self.out = out
        self.logs = out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.end = time.monotonic() + deadline_s
        self.seconds: dict[str, float] = {}

    def run(self, step: str, argv: list[str]) -> str:
        """Runs ``python -P ARGV`` as step ``step``; its stdout (the log's content). Raises StepFailed."""
        left_s = self.end - time.monotonic()
        if left_s <= 0:
            raise StepFailed(f"{step}: no time left of the check's deadline")
        print(f"gpu_check: {step} ...", flush=True)
        log = self.logs / f"{step}.log"
        start = time.monotonic()
        try:
            with open(log, "w", encoding="utf-8") as handle:
                # -P: the repository's root (the current folder) must not stand in for the carried wheel.
                done = subprocess.run([sys.executable, "-P", *argv], stdout=subprocess.PIPE, stderr=handle, text=True,
                                      timeout=left_s, check=False)
        except subprocess.TimeoutExpired:
            self.seconds[step] = round(time.monotonic() - start, 1)
            raise StepFailed(f"{step}: still running at the check's deadline (log: {log})") from None
        self.seconds[step] = round(time.monotonic() - start, 1)
        with open(log, "a", encoding="utf-8") as handle:
            handle.write(done.stdout)
        if done.returncode != 0:
            tail = "".join(log.read_text(encoding="utf-8").splitlines(keepends=True)[-15:])
            raise StepFailed(f"{step}: exit {done.returncode} (log: {log}); its last lines:\n{tail}")
        print(f"gpu_check: {step} done in {self.seconds[step]} s", flush=True)
        return done.stdout

    def drivemrp(self, step: str, *args: str) -> str:
        return self.run(step, ["-m", "drivemrp", *args])


def last_json(text: str) -> dict:
    """The JSON object on the last line that holds one (the ``--json`` of a bench)."""
    for line in reversed(text.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise ValueError("no JSON line in the output")


def check_environment(figures: dict, environment: dict, *, dry_run: bool, site: str) -> None:
    figures.update(python=environment["python"], versions=environment["versions"], gpu=environment["gpu"],
                   gpus=environment["gpus"], jax_backend=environment["jax_backend"])
    if not environment["drivemrp_from"].startswith(site):
        raise StepFailed(f"environment: drivemrp was imported from {environment['drivemrp_from']}, not from the "
                         f"carried wheels in {site}")
    if Path(environment["prefix"]).resolve() == (Path.cwd() / ".venv").resolve():
        raise StepFailed("environment: this is the project's .venv; the check runs on the image's own Python")
    if not dry_run and not environment["torch_cuda"]:
        raise StepFailed("environment: torch sees no CUDA GPU")


def bench_kernel(check: Check, figures: dict, *, dry_run: bool) -> None:
    sim = last_json(check.drivemrp("bench_sim", "bench", "sim", "--json",
                                   # Two batch sizes (64,000 and 256,000 candidates; about 77 KB of device memory each
                                   # on the CPU): each shape compiles anew.
                                   *(["--quick"] if dry_run else ["--scenes", "100", "400"])))
    figures.update(kernel_device=sim["device"], kernel_candidates_per_s=sim["candidates_per_s"],
                   kernel_best_batch=sim["best_batch"], kernel_cpu_candidates_per_s=sim.get("cpu_candidates_per_s"),
                   kernel_speedup_vs_cpu=sim.get("speedup_vs_cpu"))


def bench_training(check: Check, figures: dict, *, dry_run: bool) -> None:
    bench_train = ["bench", "train", "--json"] + (["--batch-sizes", "1", "--steps", "2"] if dry_run else
                                                  ["--full-size", "--batch-sizes", "1", "2", "--steps", "5"])
    train_bench = last_json(check.drivemrp("bench_train", *bench_train))
    figures["train_bench"] = [{key: row.get(key) for key in ("batch_size", "tokens_per_s", "peak_memory_gib")}
                              for row in train_bench.get("per_batch_size", [])]


def run_steps(check: Check, figures: dict, *, dry_run: bool, site: str) -> None:
    out = check.out
    check_environment(figures, json.loads(check.run("environment", ["-c", ENVIRONMENT_PROBE]).strip()),
                      dry_run=dry_run, site=site)

    # The two benches stand apart from the run below: one failing (memory, say) is reported and the rest goes on.
    for bench in (bench_kernel, bench_training):
        try:
            bench(check, figures, dry_run=dry_run)
        except (StepFailed, ValueError, KeyError) as failure:
            figures["failed"].append(str(failure).splitlines()[0])
            print(f"gpu_check: {failure}", file=sys.stderr)

    dataset, model = out / "dataset", out / "model"
    check.drivemrp("synth", "synth", "--out", str(dataset), "--num-samples", "64", "--no-progress")
    if not (model / "config.json").exists():
        check.drivemrp("make_model", "vlm", "tiny", "--arch", "qwen2_5_vl", "--dims",
                       "tiny" if dry_run else "qwen2_5_vl_7b", "--data", str(dataset), "--out", str(model))
    steps = 2 if dry_run else 10
    check.drivemrp("train", "train", "--config", "configs/train/qwen2_5_vl_7b_lora.yaml",
                   "--set", f"model={model}", "--set", f"data={dataset}", "--set", f"output_dir={out / 'train'}",
                   "--set", f"optim.max_steps={steps}", "--set", "optim.gradient_accumulation=1",
                   "--set", "eval_split=", "--set", "report_to=none",
                   "--set", f"save_steps={steps}", "--set", "logging_steps=1")
    summary = json.loads((out / "train" / "train_summary.json").read_text(encoding="utf-8"))
    figures.update(train_steps=summary["global_step"],
                   train_tokens_per_s_per_gpu=summary["speed"].get("tokens_per_s_per_process"),
                   train_peak_gpu_memory_gib=summary["speed"].get("peak_gpu_memory_gib"))

    predictions = out / "predictions.jsonl"
    check.drivemrp("predict", "predict", "--model", str(model), "--adapter", str(out / "train" / "adapter"),
                   "--data", str(dataset), "--split", "test", "--out", str(predictions),
                   "--max-samples", "4" if dry_run else "8", "--max-new-tokens", "16" if dry_run else "64",
                   "--dtype", "bf16", "--batch-size", "4", "--no-progress")
    figures["predicted"] = sum(1 for line in predictions.read_text(encoding="utf-8").splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/gpu-check"))
    parser.add_argument("--site", required=True, help="the folder the carried wheels were installed into")
    parser.add_argument("--dry-run", action="store_true", help="the same steps on the CPU at tiny dimensions")
    parser.add_argument("--deadline-s", type=float, default=480.0, help="the whole check's time (default 8 min)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    check = Check(args.out, args.deadline_s)
    figures: dict = {"gpu_check": "dry-run" if args.dry_run else "gpu", "ok": False, "failed": []}
    start = time.monotonic()
    try:
        run_steps(check, figures, dry_run=args.dry_run, site=os.path.realpath(args.site))
    except StepFailed as failure:
        figures["failed"].append(str(failure).splitlines()[0])
        print(f"gpu_check: {failure}", file=sys.stderr)
    figures["ok"] = not figures["failed"]
    figures["seconds"] = check.seconds
    figures["total_s"] = round(time.monotonic() - start, 1)
    line = json.dumps(figures)
    (args.out / "gpu_check.json").write_text(line + "\n", encoding="utf-8")
    print(line)
    return 0 if figures["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
