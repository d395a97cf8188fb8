# Parameters of the sim twin's robots beyond the nodes' own defaults (ROS 2 parameter file:
# `ros2 run ... --ros-args --params-file`, or a launch Node's parameters). The truth that
# scripts/run_graph.sh, docker/robot.sh and launch/*.launch.py read through owc_bringup.graph;
# what depends on the run (robot count, checkpoint, lockstep or realtime) is added there.
# tests/test_launch_descriptions.py checks every key against the node's parameter dataclass.
/**/transceiver:
  ros__parameters:
    link: sim           # chips on owc/light_out -> the sim's optical channel (8 kbit/s, 25 ms)
