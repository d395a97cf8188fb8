#!/usr/bin/env bash
# One robot's nodes in one container, under the namespace /robot$ROBOT_ID:
#   toio_node (BLE cube), camera_node, linescan_node (+ Sim2Real), transceiver_node (serial
#   Arduino), policy_node. Settings come from the environment (docker-compose.yml). If any node
#   exits, the others are stopped and the container exits with that node's status, so the
#   restart policy brings the whole robot back rather than half of it.
set -eo pipefail
: "${ROBOT_ID:?set ROBOT_ID (0, 1, ...)}"
: "${CUBE_NAME:=}" "${CAMERA_SOURCE:=/dev/video0}" "${SERIAL_PORT:=/dev/ttyUSB0}"
: "${SIM2REAL_MODEL:=}" "${CHECKPOINT:=}" "${N_ROBOTS:=3}" "${ESTOP_TOPIC:=/estop}"
. /opt/ros/jazzy/setup.bash
. /opt/owc/ros2_ws/install/setup.bash
ns="/robot$ROBOT_ID"
run() { ros2 run "$@" & pids+=($!); }
pids=()
run owc_hw toio_node --ros-args -r __ns:="$ns" -p cube_name:="$CUBE_NAME" \
    -p estop_topic:="$ESTOP_TOPIC" ${TOIO_ARGS:-}
run owc_hw camera_node --ros-args -r __ns:="$ns" -p source:="$CAMERA_SOURCE" ${CAMERA_ARGS:-}
run owc_hw linescan_node --ros-args -r __ns:="$ns" -p sim2real_model:="$SIM2REAL_MODEL"
run owc_hw transceiver_node --ros-args -r __ns:="$ns" -p link:=serial -p mode:=realtime \
    -p serial_port:="$SERIAL_PORT" -p n_slots:="$N_ROBOTS"
if [ -n "$CHECKPOINT" ]; then
  run owc_policy policy_node --ros-args -r __ns:="$ns" -p checkpoint:="$CHECKPOINT" \
      -p mode:=realtime
fi
trap 'kill -INT "${pids[@]}" 2>/dev/null; wait' INT TERM
set +e
wait -n "${pids[@]}"
rc=$?
kill -INT "${pids[@]}" 2>/dev/null
wait
exit "$rc"
