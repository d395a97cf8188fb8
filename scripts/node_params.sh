# shellcheck shell=bash
# The node parameters of the owc graph, in one place. Both launchers source this file and take
# every link, timing and mode parameter from the functions below:
#   scripts/run_graph.sh   sim twin (--link sim), firmware in the loop (--link serial), --mode hw
#   docker/robot.sh        one robot of the rig in its container
# so the rig container cannot start a robot differently from the graphs the tests run (it once
# started the serial transceiver without slot_ms and got the sim link's 25 ms, which SerialLink
# refuses: the container restarted in a loop). tests/test_launchers.py checks that both source
# this file, that neither sets these parameters by itself, and that what they pass is accepted
# by SerialLink's and the nodes' own checks. Per-robot device settings (cube name, camera,
# serial device, Sim2Real model) stay with each launcher: they belong to the site, not the graph.
#
# Only defines names (bash: arrays); sourcing it starts and changes nothing else. Each function
# leaves its parameters in the array OWC_ARGS, e.g.
#   owc_transceiver_args serial realtime 3 /dev/ttyUSB0
#   ros2 run owc_hw transceiver_node --ros-args "${OWC_ARGS[@]}"

# The Arduino firmware sends at 2 kbit/s: a beacon frame (15-byte payload) is 88 ms on air
# (owc_hw.serial_link.firmware_frame_ms) and SerialLink refuses a slot shorter than that. The
# transceiver's own default, 25 ms, is for the 8 kbit/s sim link. 200 ms leaves room for the
# serial hop and for the offset between the hosts' clocks that align the TDMA epochs.
OWC_SERIAL_SLOT_MS=200
# Over the serial link each robot sends once a TDMA cycle (n_robots * slot): the policy keeps the
# frames heard within one cycle plus this margin, so it never forgets a robot between two beacons.
OWC_FRAME_AGE_MARGIN_MS=100

# owc_transceiver_args LINK MODE N_ROBOTS [SERIAL_PORT]: transceiver_node's parameters.
#   LINK sim: the sim twin's optical channel (node defaults: 8 kbit/s, 25 ms slots).
#   LINK serial: the Arduino on SERIAL_PORT; realtime only (the MCUs keep their own time).
owc_transceiver_args() {
  local link=$1 mode=$2 n=$3 port=${4:-}
  case $link in
    sim) OWC_ARGS=(-p link:=sim -p mode:="$mode" -p n_slots:="$n") ;;
    serial)
      [ "$mode" = realtime ] || { echo "node_params.sh: link serial runs realtime" >&2; return 2; }
      [ -n "$port" ] || { echo "node_params.sh: link serial needs a serial port" >&2; return 2; }
      OWC_ARGS=(-p link:=serial -p mode:=realtime -p n_slots:="$n"
                -p slot_ms:="$OWC_SERIAL_SLOT_MS.0" -p serial_port:="$port") ;;
    *) echo "node_params.sh: link sim or serial, not $link" >&2; return 2 ;;
  esac
}

# owc_policy_args CHECKPOINT MODE N_ROBOTS LINK: policy_node's parameters.
owc_policy_args() {
  local ckpt=$1 mode=$2 n=$3 link=$4
  OWC_ARGS=(-p checkpoint:="$ckpt" -p mode:="$mode")
  if [ "$link" = serial ]; then
    local ms=$((n * OWC_SERIAL_SLOT_MS + OWC_FRAME_AGE_MARGIN_MS)) age
    printf -v age '%d.%03d' $((ms / 1000)) $((ms % 1000))
    OWC_ARGS+=(-p frame_max_age_s:="$age")
  fi
}
