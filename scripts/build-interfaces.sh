#!/usr/bin/env bash
# Build the ROS 2 interface package vsr_interfaces (messages, services, the Evolve action) with
# rosidl from the PyPI wheels, and install it into the virtual environment (no sourcing needed:
# the venv is the install prefix). Called by scripts/setup.sh; skipped while vsr_interfaces/ is
# unchanged (a hash in .venv/.stamp-interfaces).
#
#   bash scripts/build-interfaces.sh          # VENV=/path/to/venv to use another environment
#
# Needs cmake (a wheel), a C/C++ compiler (Debian/Ubuntu: apt-get install build-essential) and the
# rosidl/ament wheels of requirements.txt. The wheels' exported CMake targets name the include
# folders of the machine that built them (Python's, numpy's); they are rewritten to this
# environment's before the build (idempotent; redone after every pip install).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${VENV:-$ROOT/.venv}"
VPY="$VENV/bin/python"
SRC="$ROOT/vsr_interfaces"
STAMP="$VENV/.stamp-interfaces"
BUILD="$VENV/var/build/vsr_interfaces"

log() { printf 'interfaces: %s\n' "$*" >&2; }
die() { printf 'interfaces: error: %s\n' "$*" >&2; exit 1; }

want="$(cd "$ROOT" && find vsr_interfaces scripts/build-interfaces.sh -type f -print0 | LC_ALL=C sort -z \
  | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ "$want" = "$(cat "$STAMP" 2>/dev/null || true)" ] \
  && "$VPY" -c 'import vsr_interfaces.msg, vsr_interfaces.srv, vsr_interfaces.action' 2>/dev/null; then
  log "up to date (stamp $STAMP)"
  exit 0
fi
command -v c++ >/dev/null 2>&1 || die "no C++ compiler: on Debian/Ubuntu run: apt-get install build-essential"
[ -x "$VENV/bin/cmake" ] || die "cmake is not installed in $VENV (pip install -r requirements.txt)"

log "rewriting the wheels' include folders in $VENV/share/*/cmake to this environment's"
"$VPY" - "$VENV" <<'PY'
import re, sys, sysconfig
from pathlib import Path

import numpy

venv = Path(sys.argv[1])
python_include = sysconfig.get_paths()["include"]
numpy_include = numpy.get_include()
patterns = [(re.compile(r'[^";]*/include/python3\.\d+'), python_include),
            (re.compile(r'[^";]*/numpy/_?core/include'), numpy_include)]
changed = 0
for path in venv.glob("share/*/cmake/*.cmake"):
    text = path.read_text()
    new = text
    for pattern, real in patterns:
        new = pattern.sub(lambda m: m.group(0) if Path(m.group(0)).exists() else real, new)
    if new != text:
        path.write_text(new)
        changed += 1
print(f"interfaces: {changed} CMake files rewritten", file=sys.stderr)
PY

log "building $SRC"
mkdir -p "$(dirname "$BUILD")"
export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
cmake -S "$SRC" -B "$BUILD" -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$VPY" \
  -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release -Wno-dev >"$BUILD.log" 2>&1 \
  || { tail -30 "$BUILD.log" >&2; die "cmake configure failed (log: $BUILD.log)"; }
cmake --build "$BUILD" -j "$(nproc)" >>"$BUILD.log" 2>&1 \
  || { tail -30 "$BUILD.log" >&2; die "build failed (log: $BUILD.log)"; }
cmake --install "$BUILD" >>"$BUILD.log" 2>&1 || { tail -30 "$BUILD.log" >&2; die "install failed"; }
"$VPY" -c 'import vsr_interfaces.msg, vsr_interfaces.srv, vsr_interfaces.action' \
  || die "vsr_interfaces was built but does not import"
echo "$want" >"$STAMP"
log "installed vsr_interfaces into $VENV"
