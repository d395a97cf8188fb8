#!/usr/bin/env bash
# One robot's nodes in one container, under the namespace /robot$ROBOT_ID:
#   toio_node (BLE cube), camera_node, linescan_node (+ Sim2Real), transceiver_node (serial
#   Arduino), policy_node (with CHECKPOINT; the line scan then refuses a camera FOV the
#   checkpoint was not trained at). Device settings come from the environment
#   (docker-compose.yml); the nodes, link, timing and mode parameters from owc_graph of
#   scripts/node_params.sh (owc_bringup.graph + config/link_serial.yaml), the description
#   scripts/run_graph.sh and launch/rig.launch.py use (tests/test_launchers.py). If any node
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
# The nodes and their parameters: the launch description (owc_graph: owc_bringup.graph and
# config/link_serial.yaml, the same as run_graph.sh --mode hw and launch/rig.launch.py).
graph_args=(--robot-id "$ROBOT_ID" --n-robots "$N_ROBOTS" --checkpoint "$CHECKPOINT"
            --serial-port "$SERIAL_PORT" --cube-name "$CUBE_NAME" --camera-source "$CAMERA_SOURCE"
            --sim2real-model "$SIM2REAL_MODEL" --estop-topic "$ESTOP_TOPIC")
NODES=$(owc_graph rig "${graph_args[@]}") || { echo "robot.sh: no launch description" >&2; exit 1; }
while IFS= read -r line; do
  eval "node=($line)"              # shell-quoted by owc_bringup.graph (shlex.join)
  # shellcheck disable=SC2086  # TOIO_ARGS / CAMERA_ARGS: extra words, split on purpose
  case ${node[0]} in
    toio) run "${node[@]}" ${TOIO_ARGS:-} ;;
    camera) run "${node[@]}" ${CAMERA_ARGS:-} ;;
    *) run "${node[@]}" ;;
  esac
done <<< "$NODES"
[ "${OWC_DRY_RUN:-0}" = 1 ] && exit 0
trap 'kill -INT "${pids[@]}" 2>/dev/null; wait' INT TERM
set +e
wait -n "${pids[@]}"
rc=$?
kill -INT "${pids[@]}" 2>/dev/null
wait
exit "$rc"
