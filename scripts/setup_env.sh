#!/usr/bin/env bash
# Create the virtual environment .venv (if missing) and install DriveMRP with pinned dependencies.
# Usage: scripts/setup_env.sh EXTRA   (EXTRA: all | dev | mutation | sim | sources | render | vlm | eval | review | ray)
# Re-running is cheap: it reinstalls only when pyproject.toml or the constraints changed.
set -euo pipefail
cd "$(dirname "$0")/.."
extra="${1:-all}"
python="${PYTHON:-python3}"
venv="${DRIVEMRP_VENV:-.venv}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
stamp="$venv/.drivemrp-install"
want="$(cat pyproject.toml requirements/constraints.txt | sha256sum | cut -c1-16)-$extra"
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
  echo "installing drivemrp[$extra] into $venv (pinned by requirements/constraints.txt) ..."
  # torch is named here, pinned, in the same step as the rest: a range elsewhere would pull a CUDA build.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -c requirements/constraints.txt "torch==2.13.0" -e ".[$extra]" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  case "$extra" in
    all|dev|mutation|sources)
      # The CommonRoad scene source reads scenarios with commonroad-io, whose pin protobuf==3.20.2 conflicts with
      # Ray's protobuf>=3.20.3: installed without its dependencies (its XML reader needs only lxml, iso3166 and
      # omegaconf, which the sources extra brings; it never imports protobuf).
      "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
        "$(grep -i '^commonroad-io==' requirements/constraints.txt)" 2> >(grep -v "is ignored: it is neither" >&2)
      ;;
  esac
  echo "$want" > "$stamp"
fi
