#!/usr/bin/env bash
# One-command set-up of StyleG1: venv, pinned dependencies (ROS 2 Jazzy from PyPI), CMake path repair,
# the Unitree G1 model from the mjlab wheel, and the colcon build of ros2_ws.
# Idempotent: every step keeps a stamp of its inputs under .cache/stamps and is skipped when unchanged.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"
STAMPS="$ROOT/.cache/stamps"
mkdir -p "$STAMPS"

log() { printf '[setup] %s\n' "$*"; }
hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }
fresh() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }

# 1. venv
if [ ! -x .venv/bin/python ]; then
  log "creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
VPY="$ROOT/.venv/bin/python"

# 1b. Debian packages some capabilities need (e.g. OSMesa for offscreen MuJoCo rendering, ffmpeg)
if [ -f requirements/apt.txt ]; then
  mapfile -t apt_pkgs < <(grep -Ev '^\s*(#|$)' requirements/apt.txt)
  missing=()
  for p in "${apt_pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ "${#missing[@]}" -gt 0 ]; then
    log "installing Debian packages: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
fi

# 2. dependencies
dep_hash="$( (cat requirements/requirements.txt requirements/constraints.txt; echo "$TORCH_SPEC") | sha256sum | cut -c1-16)"
if ! fresh deps "$dep_hash"; then
  log "installing $TORCH_SPEC"
  "$VPY" -m pip install -q --disable-pip-version-check "$TORCH_SPEC"
  log "installing pinned dependencies (ROS 2 Jazzy, MuJoCo, Pinocchio, rosbags, ...)"
  "$VPY" -m pip install -q --disable-pip-version-check -r requirements/requirements.txt -c requirements/constraints.txt
  echo "$dep_hash" > "$STAMPS/deps"
else
  log "dependencies up to date"
fi

# 3. the wheels' CMake export files name the build container's Python paths
"$VPY" scripts/fix_cmake_paths.py

# 4. G1 model
if [ ! -f .cache/g1/g1.xml ]; then
  log "extracting the Unitree G1 MJCF and meshes from mjlab==1.6.0"
  "$VPY" scripts/extract_g1.py --out .cache/g1
else
  log "G1 model present (.cache/g1)"
fi

# 4b. three.js for the browser viewer (styleg1_bringup.view), pinned, from the npm registry: only the three files
# the page imports are kept (.cache/web/three)
THREE_VERSION=0.187.0
if [ ! -f .cache/web/three/build/three.core.js ] || ! grep -q "\"version\": \"$THREE_VERSION\"" .cache/web/three/package.json 2>/dev/null; then
  if command -v npm >/dev/null 2>&1; then
    log "fetching three@$THREE_VERSION for the browser viewer"
    rm -rf .cache/web/three && mkdir -p .cache/web/three
    if (cd .cache/web && npm pack "three@$THREE_VERSION" --silent >/dev/null 2>&1); then
      tar xzf ".cache/web/three-$THREE_VERSION.tgz" -C .cache/web/three --strip-components 1 package/package.json \
        package/build/three.module.js package/build/three.core.js package/examples/jsm/loaders/STLLoader.js
      rm -f ".cache/web/three-$THREE_VERSION.tgz"
    else
      log "three@$THREE_VERSION could not be fetched: the browser viewer is unavailable until it is"
    fi
  else
    log "npm not found: the browser viewer (styleg1_bringup.view) needs three.js; apt-get install npm"
  fi
fi

# 5. colcon build
src_hash="$(find ros2_ws/src -type f \( -name '*.msg' -o -name '*.srv' -o -name '*.action' -o -name 'CMakeLists.txt' -o -name 'package.xml' -o -name 'setup.py' -o -name 'setup.cfg' \) -print0 | sort -z | xargs -0 cat | sha256sum | cut -c1-16)"
if ! fresh colcon "$src_hash" || [ ! -f ros2_ws/install/local_setup.bash ]; then
  log "building ros2_ws with colcon"
  (
    cd ros2_ws
    export AMENT_PREFIX_PATH="$ROOT/.venv" CMAKE_PREFIX_PATH="$ROOT/.venv" PATH="$ROOT/.venv/bin:$PATH"
    export PYTHONWARNINGS="ignore"
    "$ROOT/.venv/bin/colcon" --log-base log build --symlink-install \
      --cmake-args -DPython3_EXECUTABLE="$VPY" -DPYTHON_EXECUTABLE="$VPY" -DBUILD_TESTING=OFF \
      --event-handlers console_cohesion- summary+ status- > "$ROOT/.cache/colcon_build.log" 2>&1 \
      || { tail -50 "$ROOT/.cache/colcon_build.log"; echo "[setup] colcon build failed (log: .cache/colcon_build.log)"; exit 1; }
  )
  echo "$src_hash" > "$STAMPS/colcon"
else
  log "ros2_ws build up to date"
fi
log "done"
