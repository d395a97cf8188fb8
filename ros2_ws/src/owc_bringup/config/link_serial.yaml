# Parameters of a robot whose transceiver talks to an Arduino: the rig (docker/robot.sh,
# launch/rig.launch.py, run_graph.sh --mode hw) and firmware in the loop (run_graph.sh
# --link serial). ROS 2 parameter file; read through owc_bringup.graph by every launcher.
# The MCUs keep their own time, so both nodes run realtime (a lockstep round cannot be waited
# for). tests/test_launch_descriptions.py and tests/test_launchers.py check the values against
# the nodes' and SerialLink's own checks.
/**/transceiver:
  ros__parameters:
    link: serial
    mode: realtime
    # The firmware sends at 2 kbit/s: a beacon frame (15-byte payload) is 88 ms on air
    # (owc_hw.phy.firmware_frame_ms) and SerialLink refuses a shorter slot; the node's own
    # default, 25 ms, is for the 8 kbit/s sim link. 200 ms leaves room for the serial hop and
    # for the offset between the hosts' clocks that align the TDMA epochs.
    slot_ms: 200.0
/**/policy:
  ros__parameters:
    mode: realtime
    # frame_max_age_s is not here: it follows the robot count (one TDMA cycle plus a margin,
    # owc_bringup.graph.FRAME_AGE_MARGIN_S), so that a robot is never forgotten between two
    # of its beacons.
