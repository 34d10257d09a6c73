#!/usr/bin/env bash
# Idempotent setup: system packages, .venv, torch (CPU or CUDA build), pinned Python dependencies.
# Re-running is cheap: a stamp of the inputs skips the pip work when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=.venv
STAMP=$VENV/.setup-stamp
APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libglx-mesa0 libgles2 espeak-ng)

log() { printf '[setup] %s\n' "$*"; }

# --- system packages: headless GL for MuJoCo (EGL on Mesa's llvmpipe when there is no GPU); espeak-ng
#     synthesizes spoken commands for the voice tests ---
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  log "installing apt packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# --- virtual environment ---
PYTHON=${PYTHON:-}
if [ -z "$PYTHON" ]; then
  for c in python3.11 python3; do
    if command -v "$c" >/dev/null && "$c" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PYTHON=$c; break
    fi
  done
fi
[ -n "$PYTHON" ] || { echo "setup: Python 3.11 is required (set PYTHON=/path/to/python3.11)" >&2; exit 1; }
[ -x $VENV/bin/python ] || { log "creating $VENV with $PYTHON"; "$PYTHON" -m venv $VENV; }

want=$(cat requirements.lock pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -f $STAMP ] && [ "$(cat $STAMP)" = "$want" ]; then
  exit 0
fi

PIP="$VENV/bin/python -m pip"
export PIP_DISABLE_PIP_VERSION_CHECK=1
# torch: a CUDA build where an NVIDIA GPU is present, else the CPU build (a local wheel on CI machines).
if ! $VENV/bin/python -c 'import torch' 2>/dev/null; then
  if command -v nvidia-smi >/dev/null && nvidia-smi -L >/dev/null 2>&1; then
    log "NVIDIA GPU found: installing the CUDA build of torch"
    $PIP install -q "torch>=2.6"
  else
    log "no CUDA GPU: installing the CPU build of torch"
    $PIP install -q torch==2.13.0
  fi
fi
log "installing pinned dependencies (requirements.lock)"
$PIP install -q -r requirements.lock
$PIP install -q --no-deps --no-build-isolation -e .
bash scripts/build_ros_interfaces.sh  # the ROS 2 FindObject action (skills/ros2/legs_interfaces)
echo "$want" > $STAMP
log "done"
