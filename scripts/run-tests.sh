#!/usr/bin/env bash
# Set up (if needed) and run the test suite. Extra arguments go to pytest, e.g.
#
#   bash scripts/run-tests.sh                 # everything, 2 workers
#   bash scripts/run-tests.sh -m 'not slow'   # skip the slow tests
#   bash scripts/run-tests.sh tests/test_cli_info.py -n 0
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh

VENV="$ROOT/.venv"
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
# The ROS wheels do not set AMENT_PREFIX_PATH; the venv holds the ament index (share/).
export AMENT_PREFIX_PATH="$VENV"
# Keep ROS traffic on loopback (the default multicasts to the subnet) and logs out of ~/.ros.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ROS_LOG_DIR="$(mktemp -d "${TMPDIR:-/tmp}/vsr-ros-log.XXXXXX")"
export ROS_LOG_DIR
trap 'rm -rf "$ROS_LOG_DIR"' EXIT
# Tests measure behaviour, not speed: one numba/BLAS thread per worker avoids oversubscription.
export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-1}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export MPLBACKEND=Agg

# Default to 2 xdist workers unless the caller chose (-n / --numprocesses / -p no:xdist).
args=("$@")
workers=(-n 2)
for a in "${args[@]}"; do
  case "$a" in
    -n|-n*|--numprocesses|--numprocesses=*|no:xdist) workers=() ;;
  esac
done

status=0
"$VENV/bin/python" -m pytest -q "${workers[@]}" "${args[@]}" || status=$?
exit "$status"
