# Source me: a shell with the project's venv, the colcon install space and localhost-only DDS.
#     source scripts/env.sh
# Works from any directory; safe to source twice.
_ted_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
if [ ! -f "$_ted_root/.venv/bin/activate" ]; then
    echo "scripts/env.sh: no .venv yet; run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
. "$_ted_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_ted_root/install/setup.sh" ]; then
    # shellcheck disable=SC1091
    COLCON_CURRENT_PREFIX="$_ted_root/install" . "$_ted_root/install/setup.sh"
fi
# Never let DDS discovery multicast off this machine (README, Quick start: the tests, the demo
# and the benchmarks talk on loopback only).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export TED_ARRAY_ROOT="$_ted_root"
unset _ted_root
