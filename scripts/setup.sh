#!/usr/bin/env bash
# Set up (or refresh) the project's virtual environment at .venv/ in the repository root.
#
#   bash scripts/setup.sh          # idempotent; fast (no pip) when nothing changed
#
# Steps: check python3 >= 3.11 -> create .venv -> pip install requirements-dev.txt (runtime +
# test tools) at the versions of requirements.lock -> pip install -e the three ament_python
# packages -> register them in the venv's ament index -> build vsr_interfaces (rosidl, cmake)
# into the venv -> `vsr warmup` (numba cache).
#
# Environment: PYTHON=/path/to/python3.X picks the interpreter (default: python3);
# VSR_FORCE_SETUP=1 ignores the stamp and reinstalls; VSR_UNLOCKED=1 ignores the lock (newest
# allowed versions); VSR_SKIP_WARMUP=1 skips the warm-up; VSR_VERBOSE_SETUP=1 shows pip's whole
# log. Everything this prints goes to stderr.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.stamp"
PACKAGES=(vsr_sim_pkg vsr_controller_pkg vsr_evolution_pkg)
PY="${PYTHON:-python3}"

log() { printf 'setup: %s\n' "$*" >&2; }
die() { printf 'setup: error: %s\n' "$*" >&2; exit 1; }

cd "$ROOT"

# --- 1. interpreter ---------------------------------------------------------------------------
command -v "$PY" >/dev/null 2>&1 \
  || die "'$PY' not found; install Python 3.11 or newer (Debian/Ubuntu: apt-get install python3 python3-venv)"
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
  die "Python 3.11 or newer is required, '$PY' is $("$PY" -c 'import platform; print(platform.python_version())'); set PYTHON=/path/to/python3.11 (or newer)"
fi

# --- 2. virtual environment -------------------------------------------------------------------
venv_ok() { [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c 'import sys' >/dev/null 2>&1; }
if ! venv_ok; then
  # Debian/Ubuntu ship `venv` without `ensurepip` unless python3-venv is installed.
  if ! "$PY" -c 'import venv, ensurepip' >/dev/null 2>&1; then
    die "'$PY -m venv' is not available; on Debian/Ubuntu run: apt-get install python3-venv"
  fi
  log "creating $VENV with $("$PY" -c 'import sys; print(sys.executable, sys.version.split()[0])')"
  # --clear: a half-made or broken .venv (e.g. its interpreter was removed) is rebuilt.
  "$PY" -m venv --clear "$VENV" \
    || die "'$PY -m venv' failed; on Debian/Ubuntu run: apt-get install python3-venv"
fi
VPY="$VENV/bin/python"

# Serialise concurrent runs (two shells running the test command at once).
if command -v flock >/dev/null 2>&1; then
  exec 9>"$VENV/.setup.lock"
  flock 9
fi

# --- 3. dependencies and the three packages (skipped while the stamp is current) ------------
# The stamp is a hash of everything that decides what pip installs.
stamp_inputs=(requirements*.txt requirements.lock scripts/setup.sh)
for pkg in "${PACKAGES[@]}"; do stamp_inputs+=("$pkg/setup.py" "$pkg/setup.cfg"); done
want="$("$VPY" - "${stamp_inputs[@]}" <<'EOF'
import hashlib, sys
h = hashlib.sha256(sys.version.encode())
for name in sys.argv[1:]:
    h.update(name.encode() + b"\0")
    try:
        with open(name, "rb") as f:
            h.update(f.read())
    except FileNotFoundError:
        h.update(b"<missing>")
print(h.hexdigest())
EOF
)"
have="$(cat "$STAMP" 2>/dev/null || true)"
if [ -L "$VENV" ]; then
  # Another checkout's environment (the README test's throw-away copies link it): installing
  # from here would point its editable packages at this copy, which is then deleted.
  log "$VENV links to $(readlink -f "$VENV"), another checkout's: not reinstalled from here"
elif [ "${VSR_FORCE_SETUP:-0}" != "1" ] && [ "$want" = "$have" ] && [ -x "$VENV/bin/vsr" ]; then
  log "dependencies up to date (stamp $STAMP)"
else
  rm -f "$STAMP"
  req=(-r requirements-dev.txt)
  # The exact versions CI tested (scripts/lock.sh writes the lock); VSR_UNLOCKED=1 resolves the
  # newest versions that requirements-dev.txt allows instead.
  if [ -f requirements.lock ] && [ "${VSR_UNLOCKED:-0}" != "1" ]; then
    req+=(-c requirements.lock)
  fi
  log "installing dependencies (${req[*]}); this takes a few minutes the first time"
  # pip's log goes to stderr (stdout stays free for callers, as the report path of run-main.sh)
  # and only its warnings and errors, unless VSR_VERBOSE_SETUP=1
  quiet=(--quiet)
  [ "${VSR_VERBOSE_SETUP:-0}" = "1" ] && quiet=()
  "$VPY" -m pip install --disable-pip-version-check "${quiet[@]}" "${req[@]}" >&2
  log "installing the three packages in editable mode"
  editable=()
  for pkg in "${PACKAGES[@]}"; do editable+=(-e "./$pkg"); done
  # compat mode: a path entry per package (a .pth) instead of an import hook. From the
  # repository root the outer vsr_*_pkg/ folders are namespace-package candidates, and Python
  # only prefers a regular package over them when that package is found on sys.path itself.
  "$VPY" -m pip install --disable-pip-version-check --no-deps "${quiet[@]}" \
    --config-settings editable_mode=compat "${editable[@]}" >&2
  [ -x "$VENV/bin/vsr" ] || die "pip did not install $VENV/bin/vsr"
  echo "$want" >"$STAMP"
fi

# --- 4. ament index inside the venv -----------------------------------------------------------
# `pip install -e` (PEP 660) skips setup.py's data_files, so the editable packages would have no
# ament index marker, no share/<pkg>/package.xml and no share/<pkg>/config or launch in the venv:
# ament_index_python (and so `vsr ros run`, the ROS 2 equivalent of `ros2 run`) could not find
# them with AMENT_PREFIX_PATH=.venv. Install those data files by hand, exactly where a
# non-editable install (or colcon) would put them. Cheap, so done on every run (keeps package.xml current).
for pkg in "${PACKAGES[@]}"; do
  install -D -m 0644 "$pkg/resource/$pkg" "$VENV/share/ament_index/resource_index/packages/$pkg"
  install -D -m 0644 "$pkg/package.xml" "$VENV/share/$pkg/package.xml"
  # the node parameter files and the launch files, as a normal install has them
  for yaml in "$pkg"/config/*.yaml "$pkg"/launch/*.launch.yaml; do
    if [ -e "$yaml" ]; then
      install -D -m 0644 "$yaml" "$VENV/share/$pkg/$(basename "$(dirname "$yaml")")/$(basename "$yaml")"
    fi
  done
done
# Executables: `ros2 run PKG EXE` resolves <prefix>/lib/<PKG>/<EXE>; pip puts console scripts in
# bin/. Copy each package's console scripts there too (the wrappers import the editable code).
"$VPY" - "$VENV" "${PACKAGES[@]}" <<'EOF'
import os, shutil, sys
from importlib.metadata import PackageNotFoundError, distribution

venv, packages = sys.argv[1], sys.argv[2:]
for pkg in packages:
    try:
        eps = distribution(pkg).entry_points
    except PackageNotFoundError:
        continue
    for ep in eps:
        if ep.group != "console_scripts":
            continue
        src = os.path.join(venv, "bin", ep.name)
        if os.path.isfile(src):
            dst_dir = os.path.join(venv, "lib", pkg)
            os.makedirs(dst_dir, exist_ok=True)
            shutil.copy2(src, os.path.join(dst_dir, ep.name))
EOF

# --- 5. the interface package (rosidl messages, services, action), built into the venv ---------
VENV="$VENV" bash "$ROOT/scripts/build-interfaces.sh"

# --- 6. warm-up (numba cache), when the CLI has it --------------------------------------------
if [ "${VSR_SKIP_WARMUP:-0}" != "1" ] && "$VENV/bin/vsr" warmup --help >/dev/null 2>&1; then
  log "warming up (vsr warmup)"
  AMENT_PREFIX_PATH="$VENV" "$VENV/bin/vsr" warmup >&2  # stdout stays free for callers
fi
log "ready: $VENV (CLI: $VENV/bin/vsr)"
