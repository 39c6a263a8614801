#!/usr/bin/env bash
# The test command: set up .venv with every stage and the test tools, then run the suite.
# Usage: scripts/test.sh [--slow] [pytest args...]   (--slow runs only the tests marked slow)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh dev
marker="not slow"
if [ "${1:-}" = "--slow" ]; then
  marker="slow"
  shift
fi
export JAX_PLATFORMS=cpu
exec .venv/bin/python -m pytest -q -m "$marker" "$@"
