#!/usr/bin/env bash
# Build and install the LEGS ROS 2 interface package (skills/ros2/legs_interfaces: the FindObject
# action) into the venv prefix, from the ROS 2 pip wheels alone: plain CMake + ament_cmake +
# rosidl_generate_interfaces, no colcon. Idempotent: a stamp of the inputs skips the work when nothing
# changed. Installed into the venv prefix because the wheels' .so files carry no RPATH and the rclpy
# wheels' bootstrap sets LD_LIBRARY_PATH for that prefix only.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-.venv}
PREFIX=$(cd "$VENV" && pwd)
PY=$PREFIX/bin/python
PKG=skills/ros2/legs_interfaces
BUILD=build/legs_interfaces
STAMP=$PREFIX/.legs-interfaces-stamp

log() { printf '[ros-interfaces] %s\n' "$*"; }

[ -x "$PY" ] || { echo "build_ros_interfaces: $PY not found (run scripts/setup.sh)" >&2; exit 1; }
command -v cmake >/dev/null || { echo "build_ros_interfaces: cmake is required" >&2; exit 1; }

want=$( (cat "$PKG/package.xml" "$PKG/CMakeLists.txt" "$PKG"/action/*.action scripts/build_ros_interfaces.sh;
         "$PY" -m pip freeze 2>/dev/null | grep -i -E '^ros-|rosidl' ) | sha256sum | cut -d' ' -f1)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] \
   && "$PY" -c 'from legs_interfaces.action import FindObject' 2>/dev/null; then
  exit 0
fi

log "building $PKG into $PREFIX"
# This interpreter's include folders replace the wheel build machine's in the message packages'
# exported *__rosidl_generator_py targets (see CMakeLists.txt).
PY_INCLUDES=$("$PY" -c 'import sysconfig, numpy; print(sysconfig.get_paths()["include"] + ";" + numpy.get_include())')
export AMENT_PREFIX_PATH=$PREFIX CMAKE_PREFIX_PATH=$PREFIX
export PATH=$PREFIX/bin:$PATH
rm -rf "$BUILD"; mkdir -p "$(dirname "$BUILD")"
cmake -S "$PKG" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$PREFIX" \
  -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$PY" -DLEGS_PYTHON_INCLUDE_DIRS="$PY_INCLUDES" \
  -Wno-dev >"$BUILD.log" 2>&1 || { tail -n 40 "$BUILD.log" >&2; exit 1; }
cmake --build "$BUILD" -j "$(nproc)" >>"$BUILD.log" 2>&1 || { tail -n 40 "$BUILD.log" >&2; exit 1; }
cmake --install "$BUILD" >>"$BUILD.log" 2>&1 || { tail -n 40 "$BUILD.log" >&2; exit 1; }
"$PY" -c 'from legs_interfaces.action import FindObject' \
  || { echo "build_ros_interfaces: built, but 'legs_interfaces' does not import (see $BUILD.log)" >&2; exit 1; }
echo "$want" > "$STAMP"
log "done"
