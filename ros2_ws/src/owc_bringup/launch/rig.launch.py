"""ros2 launch owc_bringup rig.launch.py robot_id:=K [checkpoint:=DIR serial_port:=... ...]

One rig robot: the nodes of owc_bringup.graph.rig (the description docker/robot.sh starts,
parameters from config/link_serial.yaml), as launch_ros Nodes. Needs ROS 2 launch (the apt
ROS of the rig; the PyPI wheels have none: docker/robot.sh starts the same). Every argument is
one of rig()'s, named and typed as there (tests/test_launch_descriptions.py).
"""
from owc_bringup import graph
from owc_bringup.launching import launch_description


def generate_launch_description():
    return launch_description(graph.rig)
