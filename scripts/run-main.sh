#!/usr/bin/env bash
# The main job: set up (if needed), then the whole story with `vsr demo`: evolve a controller
# with pruning, run the best through the ROS 2 graph (prune service at t_p) while the simulator
# node records a bag, analyse and render the bag, and print the report folder.
#
#   bash scripts/run-main.sh            # report in out/main (replaced on each run)
#   bash scripts/run-main.sh --gens 60  # extra flags go to `vsr demo` (see vsr demo --help)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh

VENV="$ROOT/.venv"
OUT="$ROOT/out/main"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# Keep ROS traffic on loopback (the default multicasts to the subnet) and logs with the report.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
LOGS="$(mktemp -d "${TMPDIR:-/tmp}/vsr-main-log.XXXXXX")"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$LOGS}"
trap 'rm -rf "$LOGS"' EXIT

rm -rf "$OUT"
"$VENV/bin/vsr" demo --out "$OUT" "$@" >/dev/null
echo "main: report in:" >&2
echo "$OUT"
