#!/usr/bin/env bash
# The main job on the built-in default: no nuPlan, no model download.
# sim -> render: a dataset from procedural scenes (risk synthesis, BEV + front view, captions, gallery.png);
# vlm: a tiny random Qwen2.5-VL built offline, trained on it (every weight) for a minute, predicting the test split;
# eval: the DriveMRP metric for the tiny model and the rule-based baseline.
# Every step resumes: a rerun finishes what is missing. Usage: scripts/quickstart.sh [OUT_DIR] [NUM_SAMPLES]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/quickstart}"
num="${2:-1000}"
bash scripts/setup_env.sh all
export JAX_PLATFORMS="${JAX_PLATFORMS:-cpu}"
dm=.venv/bin/drivemrp
$dm synth --config configs/synth/default.yaml --out "$out/dataset" --num-samples "$num"
if [ ! -f "$out/tiny-qwen2_5_vl/config.json" ]; then
  $dm vlm tiny --arch qwen2_5_vl --data "$out/dataset" --out "$out/tiny-qwen2_5_vl"
fi
$dm train --config configs/train/tiny_cpu.yaml --set model="$out/tiny-qwen2_5_vl" --set data="$out/dataset" \
  --set output_dir="$out/train"
mkdir -p "$out/preds"
$dm predict --model "$out/train/model" --data "$out/dataset" --split test \
  --out "$out/preds/tiny_qwen2_5_vl.jsonl" --max-new-tokens 200
$dm baseline rules --data "$out/dataset" --split test --out "$out/preds/rules.jsonl"
$dm eval --pred "$out/preds/tiny_qwen2_5_vl.jsonl" --pred "$out/preds/rules.jsonl" --data "$out/dataset" \
  --split test --out "$out/report"
echo "done: dataset $out/dataset (see gallery.png), trained model $out/train/model, report $out/report/report.md"
