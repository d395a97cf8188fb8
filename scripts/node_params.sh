# shellcheck shell=bash
# The node parameters of the owc graph, in one place, for the shell launchers. Both source this
# file and take every node, namespace and parameter from `owc_graph`:
#   scripts/run_graph.sh   sim twin (--link sim), firmware in the loop (--link serial), --mode hw
#   docker/robot.sh        one robot of the rig in its container
# `owc_graph` prints the launch description of owc_bringup.graph, which reads the parameter
# files ros2_ws/src/owc_bringup/config/link_{sim,serial}.yaml (the truth: the rig's slot_ms
# 200, realtime over serial, ...) and adds what depends on the run (robot count, checkpoint,
# frame_max_age_s from the TDMA cycle). launch/{sim_twin,rig}.launch.py read the same
# description, so `ros2 launch` (where it exists), run_graph.sh and the rig container cannot
# start a robot differently (the container once started the serial transceiver without
# slot_ms and got the sim link's 25 ms, which SerialLink refuses: it restarted in a loop).
# tests/test_launchers.py checks that both launchers source this file, that neither sets these
# parameters by itself, and that what they pass is accepted by SerialLink's and the nodes' own
# checks; tests/test_launch_descriptions.py checks the description and the YAML.
# Per-robot device settings (cube name, camera, serial device, Sim2Real model) are arguments
# of the launchers: they belong to the site, not the graph.
#
# Only defines a function; sourcing it starts and changes nothing else.
#   owc_graph sim_twin --checkpoint DIR --robots 3 ...   (python -m owc_bringup.graph --help)
#   owc_graph rig --robot-id 1 --n-robots 3 --serial-port /dev/ttyUSB0 ...
# prints one shell-quoted line per node, NAME PKG EXE --ros-args [-r __ns:=NS] [-p k:=v]...
owc_graph() {
  local root py
  root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
  # the launchers' own checkout first (its config/), with a Python that has PyYAML: the
  # project venv here, the image's python3 (python3-yaml comes with ROS) in the rig container
  py=${OWC_GRAPH_PYTHON:-python3}
  [ -n "${OWC_GRAPH_PYTHON:-}" ] || [ ! -x "$root/.venv/bin/python" ] || py="$root/.venv/bin/python"
  PYTHONPATH="$root/ros2_ws/src/owc_bringup${PYTHONPATH:+:$PYTHONPATH}" "$py" -m owc_bringup.graph "$@"
}
