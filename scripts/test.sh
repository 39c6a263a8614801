#!/usr/bin/env bash
# The test command: set up .venv with every stage and the test tools, then run the suite.
# Usage: scripts/test.sh [--slow] [pytest args...]   (--slow runs only the tests marked slow)
#        scripts/test.sh --mutation [run.py args...]  (mutation testing with cosmic-ray, scripts/mutation;
#                                                      about an hour on 2 cores; not part of CI's run)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--mutation" ]; then
  shift
  bash scripts/setup_env.sh mutation
  export JAX_PLATFORMS=cpu
  exec .venv/bin/python scripts/mutation/run.py "$@"
fi
bash scripts/setup_env.sh dev
marker="not slow"
if [ "${1:-}" = "--slow" ]; then
  marker="slow"
  shift
fi
export JAX_PLATFORMS=cpu
exec .venv/bin/python -m pytest -q -m "$marker" "$@"
