#!/usr/bin/env bash
# The main job on the built-in default: no nuPlan, no model download.
# Builds a dataset from procedural scenes (risk synthesis -> BEV + front view -> captions -> the dataset
# folder with gallery.png), then scores the rule-based baseline on its test split with the DriveMRP metric.
# Training lands with the VLM stage.
# Usage: scripts/quickstart.sh [OUT_DIR] [NUM_SAMPLES]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/quickstart}"
num="${2:-1000}"
bash scripts/setup_env.sh all
export JAX_PLATFORMS="${JAX_PLATFORMS:-cpu}"
.venv/bin/drivemrp synth --config configs/synth/default.yaml --out "$out/dataset" --num-samples "$num"
.venv/bin/drivemrp baseline rules --data "$out/dataset" --split test --out "$out/rules_test.jsonl"
.venv/bin/drivemrp eval --pred "$out/rules_test.jsonl" --data "$out/dataset" --split test --out "$out/report"
echo "done: dataset in $out/dataset (see $out/dataset/gallery.png), metric report in $out/report/report.md"
