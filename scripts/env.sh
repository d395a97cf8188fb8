# shellcheck shell=bash
# The one ROS environment every script, test and CI run uses. Source it:  . scripts/env.sh
#  - Fast DDS over shared memory, discovery limited to this host (no multicast leaves the machine)
#  - a ROS_DOMAIN_ID of its own per run unless the caller set one (OWC_DOMAIN_ID wins), so
#    concurrent runs and tests never see each other
#  - rclpy logs under the repo, not ~/.ros
#  - the venv and the colcon install of ros2_ws on the path
OWC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export OWC_ROOT
export OWC_VENV="${OWC_VENV:-$OWC_ROOT/.venv}"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
if [ -n "${OWC_DOMAIN_ID:-}" ]; then
  export ROS_DOMAIN_ID="$OWC_DOMAIN_ID"
elif [ -z "${ROS_DOMAIN_ID:-}" ]; then
  # Take the first free domain in 1..100 and hold its lock for the life of this shell (children
  # inherit the descriptor), so concurrent runs on this host never share a domain.
  for _owc_id in $(seq 1 100); do
    exec {_owc_fd}>"/tmp/owc-ros-domain-$_owc_id.lock"
    if flock -n "$_owc_fd"; then export ROS_DOMAIN_ID=$_owc_id; break; fi
    exec {_owc_fd}>&-
  done
  [ -n "${ROS_DOMAIN_ID:-}" ] || { echo "env.sh: all ROS domains 1..100 are in use on this host" >&2; return 1; }
  unset _owc_id
fi
export ROS_LOG_DIR="${ROS_LOG_DIR:-$OWC_ROOT/.ros_log}"
mkdir -p "$ROS_LOG_DIR"
export PYTHONUNBUFFERED=1

if [ -d /opt/ros/jazzy ] && [ ! -x "$OWC_VENV/bin/python" ]; then
  # On the rig: apt-installed ROS 2 Jazzy
  # shellcheck disable=SC1091
  set +u; . /opt/ros/jazzy/setup.bash; set -u 2>/dev/null || true
else
  export VIRTUAL_ENV="$OWC_VENV"
  export PATH="$OWC_VENV/bin:$PATH"
  # colcon build of interfaces needs these; at run time ament_index finds the wheels' share/ here
  export CMAKE_PREFIX_PATH="$OWC_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$OWC_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
if [ -f "$OWC_ROOT/ros2_ws/install/setup.bash" ]; then
  # colcon's setup script is not `set -u` safe; it extends (never replaces) LD_LIBRARY_PATH,
  # which the wheels' bootstrapper needs (shared ROS2-FROM-PYPI.md).
  _owc_u=$-; set +u
  # shellcheck disable=SC1091
  COLCON_TRACE= . "$OWC_ROOT/ros2_ws/install/setup.bash"
  case $_owc_u in *u*) set -u;; esac
  unset _owc_u
fi
