"""ros2 launch owc_bringup sim_twin.launch.py checkpoint:=DIR [robots:=3 comm:=owc ...]

The sim twin: the nodes of owc_bringup.graph.sim_twin (the description scripts/run_graph.sh
starts, parameters from config/*.yaml), as launch_ros Nodes. Needs ROS 2 launch (the rig's apt
ROS); with the PyPI wheels, which have none, run scripts/run_graph.sh instead. Every argument is
one of sim_twin()'s, named and typed as there (tests/test_launch_descriptions.py).
"""
from owc_bringup import graph
from owc_bringup.launching import launch_description


def generate_launch_description():
    return launch_description(graph.sim_twin)
