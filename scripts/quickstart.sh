#!/usr/bin/env bash
# The main job on the built-in default: no nuPlan, no model download; a few minutes on 2 CPU cores after the install.
# sim -> render: a dataset from procedural scenes (risk synthesis, BEV + front view, captions, gallery.png);
# vlm: a tiny random Qwen2.5-VL built offline, every weight trained for a fixed number of steps
#      (configs/train/quickstart_cpu.yaml), predicting the test split;
# eval: the DriveMRP metric for the tiny model beside the majority and random baselines on the same samples.
# Every step resumes: a rerun finishes what is missing. Usage: scripts/quickstart.sh [OUT_DIR] [NUM_SAMPLES]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/quickstart}"
num="${2:-2000}"
bash scripts/setup_env.sh all
export JAX_PLATFORMS="${JAX_PLATFORMS:-cpu}"
dm=.venv/bin/drivemrp
$dm synth --config configs/synth/default.yaml --out "$out/dataset" --num-samples "$num"
if [ ! -f "$out/tiny-qwen2_5_vl/config.json" ]; then
  $dm vlm tiny --arch qwen2_5_vl --dims tiny_wide --data "$out/dataset" --out "$out/tiny-qwen2_5_vl"
fi
$dm train --config configs/train/quickstart_cpu.yaml --set model="$out/tiny-qwen2_5_vl" --set data="$out/dataset" \
  --set output_dir="$out/train"
mkdir -p "$out/preds"
# 280 new tokens: the longest reference answer of the tiny model's vocabulary is about 250.
$dm predict --model "$out/train/model" --data "$out/dataset" --split test \
  --out "$out/preds/tiny_qwen2_5_vl.jsonl" --max-new-tokens 280 --batch-size 16 --cut-repeats
$dm baseline majority --data "$out/dataset" --split test --out "$out/preds/majority.jsonl"
$dm baseline random --data "$out/dataset" --split test --out "$out/preds/random.jsonl"
$dm eval --pred "$out/preds/tiny_qwen2_5_vl.jsonl" --pred "$out/preds/majority.jsonl" \
  --pred "$out/preds/random.jsonl" --data "$out/dataset" --split test --out "$out/report"
echo "done: dataset $out/dataset (see gallery.png), trained model $out/train/model, report $out/report/report.md"
