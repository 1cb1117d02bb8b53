#!/usr/bin/env bash
# Build ted_array_msgs (ament_cmake) and ted_array_driver (ament_python) into install/.
# colcon stops at the root package.xml, so the nested interface package is named explicitly.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
. .venv/bin/activate
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
colcon --log-base log build --base-paths . ted_array_msgs --symlink-install \
    --event-handlers console_direct- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$VIRTUAL_ENV/bin/python" -DBUILD_TESTING=OFF
