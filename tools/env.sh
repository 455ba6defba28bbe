# Source this file (bash) to get the project's ROS 2 environment:  source tools/env.sh
#
# With a ROS 2 Jazzy installed and sourced (ROS_DISTRO=jazzy), that ROS is used and the virtual
# environment only adds the project's Python dependencies. Otherwise ROS 2 comes from the PyPI
# wheels in the virtual environment (tools/setup.sh creates it).
_whisker_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export WHISKER_ROOT="$_whisker_root"
export WHISKER_VENV="${WHISKER_VENV:-$_whisker_root/.venv}"
if [ -f "$WHISKER_VENV/bin/activate" ]; then
  # shellcheck disable=SC1091
  VIRTUAL_ENV_DISABLE_PROMPT=1 source "$WHISKER_VENV/bin/activate"
fi
if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
  # ROS from wheels: the venv is the underlay that install/setup.bash does not chain.
  export CMAKE_PREFIX_PATH="$WHISKER_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$WHISKER_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
if [ -f "$_whisker_root/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables; allow that even under `set -u`.
  case "$-" in *u*) _whisker_nounset=1; set +u ;; *) _whisker_nounset= ;; esac
  # shellcheck disable=SC1091
  source "$_whisker_root/install/setup.bash"
  [ -n "$_whisker_nounset" ] && set -u
  unset _whisker_nounset
  if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
    case ":$AMENT_PREFIX_PATH:" in
      *":$WHISKER_VENV:"*) ;;
      *) export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:$WHISKER_VENV" ;;
    esac
  fi
fi
# Keep DDS traffic on this machine unless the user says otherwise (see README, two machines).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _whisker_root
