#!/usr/bin/env bash
# The main job: set up (if needed), simulate the biped on flat ground with a sinusoidal gait,
# record and render it (GIF animation, PNG film strip), and print where the report lies.
#
#   bash scripts/run-main.sh
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh

VENV="$ROOT/.venv"
OUT="$ROOT/out/main"
mkdir -p "$OUT"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$OUT/ros-log}"

EPISODE=(--morphology biped-4x3 --terrain flat --controller sinusoid:2.0:-1.0 --duration 10 --t-start 2)

trap 'rm -f "$OUT/summary.json.tmp"' EXIT

echo "main: simulating (${EPISODE[*]})" >&2
"$VENV/bin/vsr" simulate "${EPISODE[@]}" --json >"$OUT/summary.json.tmp"
mv "$OUT/summary.json.tmp" "$OUT/summary.json"

echo "main: rendering" >&2
"$VENV/bin/vsr" simulate "${EPISODE[@]}" --record "$OUT/biped.npz" --json >/dev/null
"$VENV/bin/vsr" render "$OUT/biped.npz" --out "$OUT/biped.gif"
"$VENV/bin/vsr" render "$OUT/biped.npz" --out "$OUT/biped.png"

echo "main: report in:" >&2
echo "$OUT"
