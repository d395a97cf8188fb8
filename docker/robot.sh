#!/usr/bin/env bash
# One robot's nodes in one container, under the namespace /robot$ROBOT_ID:
#   toio_node (BLE cube), camera_node, linescan_node (+ Sim2Real), transceiver_node (serial
#   Arduino), policy_node. Device settings come from the environment (docker-compose.yml); the
#   link, timing and mode parameters from scripts/node_params.sh, the same file
#   scripts/run_graph.sh uses (tests/test_launchers.py keeps the two from drifting). If any node
#   exits, the others are stopped and the container exits with that node's status, so the
#   restart policy brings the whole robot back rather than half of it.
#   OWC_DRY_RUN=1: print each node's command line instead of starting it (no ROS needed).
set -eo pipefail
: "${ROBOT_ID:?set ROBOT_ID (0, 1, ...)}"
: "${CUBE_NAME:=}" "${CAMERA_SOURCE:=/dev/video0}" "${SERIAL_PORT:=/dev/ttyUSB0}"
: "${SIM2REAL_MODEL:=}" "${CHECKPOINT:=}" "${N_ROBOTS:=3}" "${ESTOP_TOPIC:=/estop}"
: "${OWC_HOME:=/opt/owc}"   # the image's checkout (docker/Dockerfile: WORKDIR /opt/owc)
# shellcheck disable=SC1091
. "$OWC_HOME/scripts/node_params.sh"
ns="/robot$ROBOT_ID"
pids=()
if [ "${OWC_DRY_RUN:-0}" = 1 ]; then
  run() { local name=$1; shift; printf '%s: ros2 run' "$name"; printf ' %q' "$@"; echo; }
else
  # shellcheck disable=SC1091
  . /opt/ros/jazzy/setup.bash
  # shellcheck disable=SC1091
  . "$OWC_HOME/ros2_ws/install/setup.bash"
  run() { shift; ros2 run "$@" & pids+=($!); }
fi
# shellcheck disable=SC2086  # TOIO_ARGS / CAMERA_ARGS: extra words, split on purpose
run toio owc_hw toio_node --ros-args -r __ns:="$ns" -p cube_name:="$CUBE_NAME" \
    -p estop_topic:="$ESTOP_TOPIC" ${TOIO_ARGS:-}
# shellcheck disable=SC2086
run camera owc_hw camera_node --ros-args -r __ns:="$ns" -p source:="$CAMERA_SOURCE" ${CAMERA_ARGS:-}
run linescan owc_hw linescan_node --ros-args -r __ns:="$ns" -p sim2real_model:="$SIM2REAL_MODEL"
owc_transceiver_args serial realtime "$N_ROBOTS" "$SERIAL_PORT"
run transceiver owc_hw transceiver_node --ros-args -r __ns:="$ns" "${OWC_ARGS[@]}"
if [ -n "$CHECKPOINT" ]; then
  owc_policy_args "$CHECKPOINT" realtime "$N_ROBOTS" serial
  run policy owc_policy policy_node --ros-args -r __ns:="$ns" "${OWC_ARGS[@]}"
fi
[ "${OWC_DRY_RUN:-0}" = 1 ] && exit 0
trap 'kill -INT "${pids[@]}" 2>/dev/null; wait' INT TERM
set +e
wait -n "${pids[@]}"
rc=$?
kill -INT "${pids[@]}" 2>/dev/null
wait
exit "$rc"
