#!/usr/bin/env bash
# GPU readiness, one prepared run on a machine with a CUDA GPU (not part of CI; there is no GPU there):
#   1. drivemrp bench train --full-size: a random model at Qwen2.5-VL-7B's dimensions, bf16, LoRA r 64,
#      training tokens/s and peak memory per batch size;
#   2. a short real-dimension run through the commands users run: a 64-sample dataset, random weights at the
#      7B dimensions (vlm tiny --dims qwen2_5_vl_7b), `drivemrp train` with the paper's config for 10 steps,
#      `drivemrp predict` on 8 test samples with the adapter; prints tokens/s per GPU and the peak memory.
# Usage: scripts/gpu_check.sh [OUT_DIR]   (default runs/gpu-check; about 40 GB of disk for the weights and checkpoints)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/gpu-check}"
bash scripts/setup_env.sh all
py=.venv/bin/python
dm=.venv/bin/drivemrp
$py -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'gpu_check: torch sees no CUDA GPU (install a CUDA build of torch 2.13.0 in .venv)')"
$dm bench train --full-size --batch-sizes 1 2 --steps 5
$dm synth --out "$out/dataset" --num-samples 64 --no-progress
if [ ! -f "$out/qwen7b-dims/config.json" ]; then
  $dm vlm tiny --arch qwen2_5_vl --dims qwen2_5_vl_7b --data "$out/dataset" --out "$out/qwen7b-dims"
fi
$dm train --config configs/train/qwen2_5_vl_7b_lora.yaml --set model="$out/qwen7b-dims" --set data="$out/dataset" \
  --set output_dir="$out/train" --set optim.max_steps=10 --set eval_split= --set report_to=none \
  --set save_steps=10 --set logging_steps=1
$dm predict --model "$out/qwen7b-dims" --adapter "$out/train/adapter" --data "$out/dataset" --split test \
  --out "$out/preds.jsonl" --max-samples 8 --max-new-tokens 64 --dtype bf16 --batch-size 4
$py - "$out" <<'PY'
import json, sys, torch
summary = json.load(open(f"{sys.argv[1]}/train/train_summary.json"))
speed = summary["speed"]
print(f"gpu_check: {torch.cuda.get_device_name(0)}: real-dimension training {speed['tokens_per_s_per_process']} "
      f"tokens/s per GPU, peak {speed.get('peak_gpu_memory_gib')} GiB, {summary['global_step']} steps; "
      f"predictions in {sys.argv[1]}/preds.jsonl")
PY
