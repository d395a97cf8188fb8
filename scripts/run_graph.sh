#!/usr/bin/env bash
# Start the owc node graph for N robots, one `ros2 run` (scripts/ros2_run) per node, robots under
# /robot0, /robot1, ...; record every topic to MCAP; on exit (episodes done, Ctrl-C or TERM) stop
# every node cleanly and print the arrival rates (Table II columns) and a trajectory PNG.
#
#   scripts/run_graph.sh --checkpoint DIR [--robots 3] [--mode sim|hw] [--task TASK]
#       [--comm owc|full|none] [--episodes 10] [--seed 12345] [--sync lockstep|realtime]
#       [--rate 10] [--out results/graph_run] [--label NAME] [--no-record] [--link sim|serial]
#       [--dry-run]
#
# sim: the sim node is the robots, cameras and optical channel; --episodes 0 runs until Ctrl-C /
# TERM. hw: toio_node + camera_node per robot and the transceiver over the Arduino (link serial,
# ports /dev/owc_rK or --serial-prefix), realtime; runs until Ctrl-C. --link serial (with --mode
# sim): firmware in the loop, the sim twin with the hardware transceiver: mcu_bridge_node runs one
# simulated Arduino per robot (simavr, real firmware) with optical gates from the sim's
# /owc/links, and each transceiver runs link:=serial on its pty (docs/RIG.md); realtime.
# --dry-run: print each node's command line and exit. The nodes and their parameters come from
# the launch description (owc_graph of scripts/node_params.sh: owc_bringup.graph + config/*.yaml,
# shared with docker/robot.sh and launch/*.launch.py); the world (task, FOV, ...) is the
# checkpoint's (--task, if given, must agree). Sources scripts/env.sh itself.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
ROBOTS=3 MODE=sim TASK="" COMM=owc EPISODES=10 SEED=12345 SYNC="" RATE=10 LINK=sim
CKPT="" OUT="$ROOT/results/graph_run" LABEL="" RECORD=1 SERIAL_PREFIX=/dev/owc_r DRY_RUN=0
while [ $# -gt 0 ]; do
  case $1 in
    --robots) ROBOTS=$2; shift 2;; --mode) MODE=$2; shift 2;; --task) TASK=$2; shift 2;;
    --comm) COMM=$2; shift 2;; --episodes) EPISODES=$2; shift 2;; --seed) SEED=$2; shift 2;;
    --sync) SYNC=$2; shift 2;; --rate) RATE=$2; shift 2;; --checkpoint) CKPT=$2; shift 2;;
    --out) OUT=$2; shift 2;; --label) LABEL=$2; shift 2;; --no-record) RECORD=0; shift;;
    --serial-prefix) SERIAL_PREFIX=$2; shift 2;; --link) LINK=$2; shift 2;;
    --dry-run) DRY_RUN=1; shift;;
    -h|--help) sed -n 2,20p "$0"; exit 0;;
    *) echo "run_graph.sh: unknown argument $1 (see --help)" >&2; exit 2;;
  esac
done
[ -n "$CKPT" ] || { echo "run_graph.sh: --checkpoint DIR is required" >&2; exit 2; }
case $MODE in sim|hw) ;; *) echo "run_graph.sh: --mode sim or hw, not $MODE" >&2; exit 2;; esac
case $LINK in sim|serial) ;; *) echo "run_graph.sh: --link sim or serial, not $LINK" >&2; exit 2;; esac
bad() { echo "run_graph.sh: $*" >&2; exit 2; }
case $EPISODES in ''|*[!0-9]*) bad "--episodes must be a whole number >= 0 (0 = run until stopped), not $EPISODES";; esac
case $ROBOTS in ''|*[!0-9]*) bad "--robots must be a whole number >= 1, not $ROBOTS";; esac
EPISODES=$((10#$EPISODES)) ROBOTS=$((10#$ROBOTS))
[ "$ROBOTS" -ge 1 ] || bad "--robots must be a whole number >= 1, not $ROBOTS"
[ "$LINK" = serial ] && [ "$MODE" = hw ] && bad "--link serial is for --mode sim (hw uses the real Arduinos)"
# The transceivers talk to Arduinos (real ones in hw, simulated with --link serial): link serial,
# realtime only (the MCUs keep their own time, a lockstep round cannot be waited for).
TX_LINK=sim
if [ "$LINK" = serial ] || [ "$MODE" = hw ]; then
  TX_LINK=serial
  [ "${SYNC:-realtime}" = realtime ] \
    || bad "--mode hw and --link serial need --sync realtime (the MCUs keep their own time)"
  SYNC=realtime
fi
SYNC=${SYNC:-lockstep}
LABEL=${LABEL:-$COMM}
# shellcheck disable=SC1091
. "$ROOT/scripts/node_params.sh"
RUN="$ROOT/scripts/ros2_run"
SUMMARY="$OUT.jsonl" MCAP="$OUT.mcap" PNG="$OUT.png" LOGS="$OUT.logs"
PIDS=()
if [ $DRY_RUN = 1 ]; then
  start() { local name=$1; shift; printf '%s:' "$name"; printf ' %q' "$@"; echo; }
else
  # shellcheck disable=SC1091
  set +u; . "$ROOT/scripts/env.sh"; set -u
  mkdir -p "$(dirname "$OUT")"
  rm -rf "$LOGS"; mkdir -p "$LOGS"
  rm -f "$SUMMARY" "$MCAP"
  start() {  # start NAME PKG EXE ARGS...: in its own process group, output to LOGS/NAME.log
    local name=$1; shift
    setsid "$RUN" "$@" > "$LOGS/$name.log" 2>&1 &
    PIDS+=($!)
  }
fi
stop_all() {
  trap - INT TERM
  for pid in "${PIDS[@]}"; do kill -INT -- "-$pid" 2>/dev/null || true; done
  local t=0
  while [ $t -lt 50 ]; do
    local alive=0
    for pid in "${PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && break
    sleep 0.1; t=$((t + 1))
  done
  for pid in "${PIDS[@]}"; do kill -KILL -- "-$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap 'echo "[run_graph] stopping"; stop_all; INTERRUPTED=1' INT TERM
INTERRUPTED=0

# The nodes, namespaces and parameters: the launch description (owc_graph, scripts/node_params.sh:
# owc_bringup.graph and its config/*.yaml, the same as launch/sim_twin.launch.py), started here
# in its order. The checkpoint goes to the sim and the line scans too: their world is the
# checkpoint's, and a disagreeing world parameter stops the node at start (exit 2).
# --episodes N sets the sim's block N: episode k is env k of evaluate(episodes=N, batch_size=N).
PORTS="$OUT.mcu"                 # firmware in the loop: the simulated MCUs' ptys
graph_args=(--checkpoint "$CKPT" --robots "$ROBOTS" --comm "$COMM" --episodes "$EPISODES"
            --seed "$SEED" --sync "$SYNC" --rate "$RATE" --summary "$SUMMARY" --link "$LINK"
            --mode "$MODE" --ports "$PORTS" --serial-prefix "$SERIAL_PREFIX")
[ -n "$TASK" ] && graph_args+=(--task "$TASK")
[ $RECORD = 1 ] && graph_args+=(--mcap "$MCAP")
NODES=$(owc_graph sim_twin "${graph_args[@]}") || { echo "[run_graph] no launch description" >&2; exit 1; }
SIM_PID_INDEX=""
while IFS= read -r line; do
  eval "node=($line)"              # shell-quoted by owc_bringup.graph (shlex.join)
  if [ "${node[0]}" = bridge ] && [ $DRY_RUN = 0 ]; then
    make -s -C "$ROOT/ros2_ws/src/owc_hw/firmware" all sim
    rm -rf "$PORTS"
  fi
  [ "${node[0]}" = sim ] && SIM_PID_INDEX=${#PIDS[@]}
  start "${node[@]}"
  if [ "${node[0]}" = bridge ] && [ $DRY_RUN = 0 ]; then  # the transceivers open its ports
    for ((t = 0; t < 100; t++)); do [ -e "$PORTS/robot$((ROBOTS - 1))" ] && break; sleep 0.2; done
    [ -e "$PORTS/robot$((ROBOTS - 1))" ] || { echo "[run_graph] MCU bridge did not start:"; tail -n 5 "$LOGS/bridge.log"; stop_all; exit 1; }
  fi
done <<< "$NODES"
[ $DRY_RUN = 1 ] && exit 0
echo "[run_graph] $MODE graph (link $LINK): $ROBOTS robots, ${TASK:-task of the checkpoint}, comm $COMM, $SYNC, checkpoint $CKPT," \
     "episodes $([ "$EPISODES" = 0 ] && echo "0: until stopped" || echo "$EPISODES")" \
     "(domain $ROS_DOMAIN_ID, logs $LOGS)"

if [ "$MODE" = sim ]; then
  # the sim node exits 0 after --episodes episodes; any node dying early is an error
  SIM_PID=${PIDS[$SIM_PID_INDEX]}
  while kill -0 "$SIM_PID" 2>/dev/null && [ $INTERRUPTED = 0 ]; do
    for n in "$LOGS"/policy*.log "$LOGS"/transceiver*.log "$LOGS"/linescan*.log "$LOGS"/bridge*.log; do
      if grep -q "bad parameter" "$n" 2>/dev/null; then
        echo "[run_graph] $(basename "$n" .log) did not start:"; tail -n 3 "$n"; stop_all; exit 2
      fi
    done
    sleep 0.5
  done
  if [ $INTERRUPTED = 0 ] && ! wait "$SIM_PID"; then
    if grep -q "bad parameter" "$LOGS/sim.log"; then  # e.g. a world the checkpoint disagrees with
      echo "[run_graph] sim did not start:"; tail -n 3 "$LOGS/sim.log"; stop_all; exit 2
    fi
    echo "[run_graph] sim node failed:"; tail -n 20 "$LOGS/sim.log"; stop_all; exit 1
  fi
else
  while [ $INTERRUPTED = 0 ]; do sleep 0.5; done
fi
[ $INTERRUPTED = 1 ] || stop_all
if [ -s "$SUMMARY" ]; then
  args=(--summary "$SUMMARY" --label "$LABEL")
  [ $RECORD = 1 ] && [ -s "$MCAP" ] && args+=(--mcap "$MCAP" --png "$PNG")
  echo "| comm | arrival rate (20 steps) % | arrival rate (10 steps) % | episodes |"
  echo "|---|---|---|---|"
  python -m owc_bringup.graph_report "${args[@]}"
fi
