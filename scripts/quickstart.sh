#!/usr/bin/env bash
# The main job on the built-in default: no nuPlan, no model download.
# Today it generates procedural scenes, draws a preview and a gallery, prints their statistics, and
# synthesizes and auto-labels risk trajectories on them; later stages (rendering and the dataset,
# training, evaluation) extend it as they land.
# Usage: scripts/quickstart.sh [OUT_DIR] [NUM_SCENES]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/quickstart}"
num="${2:-1000}"
bash scripts/setup_env.sh all
export JAX_PLATFORMS="${JAX_PLATFORMS:-cpu}"
.venv/bin/drivemrp scenes generate --num "$num" --seed 0 --out "$out/scenes"
.venv/bin/drivemrp scenes show "$out/scenes/scenes-00000.npz" --out "$out/preview.png"
.venv/bin/drivemrp scenes gallery "$out/scenes" --out "$out/gallery.png"
.venv/bin/drivemrp scenes stats "$out/scenes"
.venv/bin/drivemrp simulate --scenes "$out/scenes" --out "$out/synth"
echo "done: scene files in $out/scenes, pictures in $out/preview.png and $out/gallery.png, labelled risk trajectories in $out/synth"
