# Source this file (bash) to use the project's environment without ROS installed:
#   source scripts/env.sh
# It activates the venv (whose prefix is the ament prefix of the ROS 2 Jazzy wheels) and the
# colcon install of this workspace. Run scripts/setup.sh first (the Quick start commands do).
_rs_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_rs_venv="${RING_SENSOR_VENV:-$_rs_root/.venv}"
if [ ! -f "$_rs_venv/bin/activate" ] || [ ! -f "$_rs_root/install/setup.bash" ]; then
  echo "env.sh: run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# colcon's and venv's setup scripts are not nounset-safe.
case $- in *u*) _rs_nounset=1; set +u;; *) _rs_nounset=0;; esac
# shellcheck disable=SC1091
source "$_rs_venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# shellcheck disable=SC1091
source "$_rs_root/install/setup.bash"
[ "$_rs_nounset" = 1 ] && set -u
unset _rs_root _rs_venv _rs_nounset
