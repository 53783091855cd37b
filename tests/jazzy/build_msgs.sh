#!/usr/bin/env bash
# Builds the ROS 2 interface package msgs/balancebot_msgs with the real ROS 2 Jazzy pipeline
# (colcon, ament_cmake, the rosidl generators and type supports for C, C++ and Python, on Fast
# DDS), all from the PyPI wheels of tests/python/requirements-jazzy.txt installed in a virtual
# environment (default .venv, as tests/run.sh makes it; BALANCEBOT_JAZZY_VENV overrides).
#
# Output (git-ignored): target/ros2_msgs/{build,install,log} (BALANCEBOT_ROS2_MSGS_DIR overrides).
# Use it with `source target/ros2_msgs/install/setup.bash` (PYTHONPATH, LD_LIBRARY_PATH,
# AMENT_PREFIX_PATH), then `import balancebot_msgs.msg` in that venv's Python. A second run
# rebuilds only what changed.
#
# The one step a ROS 2 install from packages does not need: the wheels' exported CMake targets
# name the include folders of the machine that built the wheels, which
# tests/jazzy/local_python_includes.cmake (CMAKE_PROJECT_INCLUDE) points at this Python's.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
venv="${BALANCEBOT_JAZZY_VENV:-$repo/.venv}"
out="${BALANCEBOT_ROS2_MSGS_DIR:-$repo/target/ros2_msgs}"
python="$venv/bin/python"

[ -x "$python" ] || { echo "build_msgs.sh: no Python at $python (make the venv first: see README, With ROS 2 Jazzy)" >&2; exit 1; }
[ -x "$venv/bin/colcon" ] || { echo "build_msgs.sh: colcon is not in $venv: pip install -r tests/python/requirements-jazzy.txt -c tests/python/constraints-jazzy.txt" >&2; exit 1; }
python_include="$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
numpy_include="$("$python" -c 'import numpy; print(numpy.get_include())')"
if [ ! -f "$python_include/Python.h" ]; then
    echo "build_msgs.sh: no Python.h in $python_include: the generated Python type support is a C extension and needs the Python headers (Debian: apt-get install python3-dev)" >&2
    exit 1
fi

# The wheels install ament packages into the venv prefix (share/<package>, lib/).
export PATH="$venv/bin:$PATH"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"

# CMake caches the packages it found: a build made against another venv starts afresh.
mkdir -p "$out"
if [ -f "$out/venv" ] && [ "$(cat "$out/venv")" != "$venv" ]; then
    rm -rf "$out/build" "$out/install"
fi
printf '%s\n' "$venv" > "$out/venv"

cd "$repo"
exec colcon --log-base "$out/log" build \
    --base-paths msgs \
    --build-base "$out/build" \
    --install-base "$out/install" \
    --cmake-args \
        -DPython3_EXECUTABLE="$python" \
        -DCMAKE_PROJECT_INCLUDE="$repo/tests/jazzy/local_python_includes.cmake" \
        -DBALANCEBOT_PYTHON_INCLUDE="$python_include" \
        -DBALANCEBOT_NUMPY_INCLUDE="$numpy_include" \
        -DBUILD_TESTING=OFF \
    "$@"
